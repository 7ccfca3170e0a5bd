"""The SGA (the greedy baseline and the selector's rollouts) equals the book SGA, bit for bit, in both kernels.

Each kernel (the C one, ``_sga.c``, and the numpy one it falls back to, ``sga_numpy``) must
assign the very paths of the book SGA (``sga_reference.reference_sga``), ties included, and its
scores must equal ``sum(path_score)`` exactly. The tests of the C kernel alone skip where it did
not build, except in CI (``CI=true``), where a missing kernel fails them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sga_reference import C_MISSING, IN_CI, needs_c, reference_sga  # tests/algorithms is on sys.path (pytest prepend)

from aicbba_daemon.algorithms import sga, sga_numpy
from aicbba_daemon.algorithms.sga import NativeCall, SgaSetup, paths_score, sga_paths, sga_scores, solve_greedy
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.heuristics import HEURISTICS
from aicbba_daemon.core.model import Problem, Scenario
from aicbba_daemon.core.scoring import path_score
from aicbba_daemon.core.validate import scenario_from_dict

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
KERNELS = ["c", "numpy"]


@contextmanager
def kernel(name: str, full_min: bool = True, flat: bool = True) -> Iterator[None]:
    """Run the SGA on one kernel; for numpy, with one way of updating the least detours (one min
    over all rows, or folding in the two new rows) and of finding each step's winner (one argmax
    over all scores, or cached per agent)."""
    with pytest.MonkeyPatch.context() as mp:
        if name == "numpy":
            mp.setattr(sga, "NATIVE", None)
            mp.setattr(sga, "_warned", True)  # its one warning is tested on its own
            mp.setattr(sga_numpy, "FULL_MIN_SIZE", 10**9 if full_min else 0)
            mp.setattr(sga_numpy, "FLAT_ARGMAX_SIZE", 10**9 if flat else 0)
        elif sga.NATIVE is None:
            if not IN_CI:
                pytest.skip(C_MISSING)
            pytest.fail(C_MISSING)
        yield


def test_the_c_kernel_is_built() -> None:
    """setup.py builds _sga.c; without a compiler the build goes on and the numpy kernel runs.
    In CI a missing C kernel fails here; elsewhere this test is skipped with the reason."""
    if sga.NATIVE is None and not IN_CI:
        pytest.skip(C_MISSING)
    assert sga.NATIVE is not None, C_MISSING


def test_the_numpy_kernel_says_once_that_it_is_the_slow_path(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """Without the C kernel the first SGA logs one warning naming the cause; later ones stay quiet."""
    monkeypatch.setattr(sga, "NATIVE", None)
    monkeypatch.setattr(sga, "_warned", False)
    p = generate("uniform", 3, 8, 0).problem
    with caplog.at_level("WARNING", logger=sga.__name__):
        sga_paths(p, "H1")
        sga_scores(p)
        solve_greedy(p, "H2")
    said = [r.getMessage() for r in caplog.records if r.name == sga.__name__]
    assert len(said) == 1 and "numpy kernel" in said[0] and "_sga.c was not built" in said[0]


def _variant(scn: Scenario, kind: str, seed: int) -> Scenario:
    """The scenario as drawn, without budgets, with half the budgets, or on a coarse grid (ties)."""
    doc = scn.to_json()
    rng = np.random.default_rng(seed)
    if kind == "unbudgeted":
        for a in doc["agents"]:
            a.update(energy=None, end=None, capacity=int(rng.integers(1, 9)))
    elif kind == "mixed":
        for a in doc["agents"]:
            if rng.random() < 0.5:
                a["energy"] = None
    elif kind == "ties":
        snap = lambda xs: [float(round(x / 25.0) * 25.0) for x in xs]  # noqa: E731
        for t in doc["tasks"]:
            t["position"], t["reward"] = snap(t["position"]), float(rng.choice([20.0, 40.0, 60.0]))
        for a in doc["agents"]:
            a["start"] = snap(a["start"])
            if a.get("end") is not None:
                a["end"] = list(a["start"])
    return scenario_from_dict(doc)


missions = st.builds(
    lambda family, n, m, seed, dim, kind: _variant(generate(family, n, m, seed, dim=dim), kind, seed),
    family=st.sampled_from(FAMILIES),
    n=st.integers(1, 6),
    m=st.integers(0, 30),
    seed=st.integers(0, 100_000),
    dim=st.sampled_from([2, 2, 3]),
    kind=st.sampled_from(["drawn", "unbudgeted", "mixed", "ties"]),
)


@pytest.mark.parametrize("name", KERNELS)
@SETTINGS
@given(scn=missions, full_min=st.booleans(), flat=st.booleans())
def test_kernel_assigns_the_reference_paths(name: str, scn: Scenario, full_min: bool, flat: bool) -> None:
    """Every heuristic: the kernel's paths are the book SGA's and solve_greedy's (for numpy, with
    each way of updating the least detours and of finding the winner)."""
    p = scn.problem
    with kernel(name, full_min, flat):
        for h in HEURISTICS:
            ref = reference_sga(p, h)
            assert sga_paths(p, h) == ref, h
            assert [list(x) for x in solve_greedy(p, h)] == ref, h


@pytest.mark.parametrize("name", KERNELS)
@SETTINGS
@given(scn=missions)
def test_kernel_scores_are_the_path_scores_bit_for_bit(name: str, scn: Scenario) -> None:
    """sga_scores equals the sum of path_score over solve_greedy's paths exactly (no tolerance),
    H4 reusing H1 only when no agent has a budget; any subset and order of heuristics too."""
    p = scn.problem
    want = [sum(path_score(p, i, path) for i, path in enumerate(solve_greedy(p, h))) for h in HEURISTICS]
    with kernel(name):
        assert sga_scores(p).tolist() == want
        assert sga_scores(p, ["H3", "H1", "H3"]).tolist() == [want[2], want[0], want[2]]


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), k=st.integers(0, 20), scale=st.sampled_from([1e-3, 1.0, 1e3]))
def test_paths_score_sums_as_numpy_does(seed: int, k: int, scale: float) -> None:
    """Short paths are summed in Python floats: the same bits as path_score's numpy sums (which add
    fewer than 8 numbers one after the other), at every length around the pairwise block."""
    doc = generate("hetero", 3, 25, seed).to_json()
    rng = np.random.default_rng(seed)
    for t in doc["tasks"]:
        t["reward"] = float(rng.uniform(0, 100) * scale)
    p = scenario_from_dict(doc).problem
    paths = [[int(j) for j in rng.permutation(25)[: min(k, 25)]], [], [int(rng.integers(25))]]
    assert paths_score(p, paths) == sum(path_score(p, i, path) for i, path in enumerate(paths))


def _two_twins() -> Scenario:
    """Two agents at the same start, four tasks in mirrored pairs with equal rewards: every bid ties."""
    agents = [{"id": f"a{i}", "start": [0.0, 0.0], "energy": 100.0} for i in range(2)]
    spots = [[10.0, 0.0], [0.0, 10.0], [-10.0, 0.0], [0.0, -10.0]]
    tasks = [{"id": f"t{j}", "position": xy, "reward": 30.0} for j, xy in enumerate(spots)]
    return scenario_from_dict({"version": 1, "name": "twins", "agents": agents, "tasks": tasks})


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("heuristic", HEURISTICS)
def test_ties_go_to_the_lower_agent_then_the_lower_task(name: str, heuristic: str) -> None:
    """With every bid equal, agent 0 takes task 0 first; the paths are the book SGA's and
    solve_greedy's."""
    p = _two_twins().problem
    with kernel(name):
        paths = sga_paths(p, heuristic)
    assert 0 in paths[0]
    assert paths == reference_sga(p, heuristic) == [list(x) for x in solve_greedy(p, heuristic)]


@pytest.mark.parametrize("name", KERNELS)
def test_zero_tasks_and_zero_capacity(name: str) -> None:
    """No task: empty paths, each score minus the start-to-end energy; capacity 0 never bids."""
    with kernel(name):
        _zero_tasks_and_zero_capacity()


def _zero_tasks_and_zero_capacity() -> None:
    p = generate("uniform", 3, 0, 1).problem
    assert sga_paths(p, "H1") == [[], [], []]
    assert sga_scores(p).tolist() == [sum(path_score(p, i, []) for i in range(3))] * 4
    doc = generate("tight", 2, 5, 2).to_json()
    doc["agents"][0]["capacity"] = 0
    p = scenario_from_dict(doc).problem
    assert all(sga_paths(p, h)[0] == [] for h in HEURISTICS)


@pytest.mark.parametrize(("name", "full_min"), [("c", True), ("numpy", True), ("numpy", False)])
@pytest.mark.parametrize("kind", ["drawn", "ties"])
@pytest.mark.parametrize(("n", "m"), [(1, 45), (2, 60)])
def test_long_paths(n: int, m: int, kind: str, name: str, full_min: bool) -> None:
    """Unlimited agents build paths of dozens of tasks (rows regrown, positions found over many
    rows, equal detours at several positions on the coarse grid, few or many tasks rescored after
    an insertion): still the book SGA's paths."""
    p = _variant(generate("loose", n, m, 7), kind, 7).problem
    with kernel(name, full_min):
        for h in HEURISTICS:
            paths = sga_paths(p, h)
            assert max(map(len, paths)) >= 16
            assert paths == reference_sga(p, h), h


@pytest.mark.parametrize("family", FAMILIES)
def test_c_and_numpy_kernels_agree_at_larger_sizes(family: str) -> None:
    """30 x 300 in every family (the numpy kernel then caches each agent's best and folds rows
    in): both kernels assign the same paths under every heuristic, so the same scores."""
    p = generate(family, 30, 300, seed=3).problem
    with kernel("c"):
        fast = [sga_paths(p, h) for h in HEURISTICS]
        fast_scores = sga_scores(p).tolist()
    with kernel("numpy", full_min=False, flat=False):
        assert fast == [sga_paths(p, h) for h in HEURISTICS]
        assert fast_scores == sga_scores(p).tolist()


def _native_call(p: Problem, lanes: int = 1) -> NativeCall:
    """A valid call of ``_sga.run`` for ``p`` and H1..H``lanes``, as the SGA makes it."""
    return NativeCall.of(SgaSetup.of(p), HEURISTICS[:lanes])


@needs_c
@pytest.mark.parametrize(
    ("name", "bad", "says"),
    [
        ("dist_tt", lambda a: a.astype(np.float32), "dist_tt"),  # the wrong type
        ("dist_tt", lambda a: a[:-1], "dist_tt"),  # too short
        ("raw", lambda a: a[:, :-1], None),  # not contiguous
        ("paths", lambda a: a[1:], "paths"),  # no room for every path
        ("plen", lambda a: a.astype(np.int32), "plen"),
        ("codes", lambda a: a + 4, "heuristic code"),
    ],
)
def test_the_c_kernel_refuses_a_malformed_buffer(name: str, bad, says: str | None) -> None:
    """Every buffer's type, length and layout is checked in C before a single write."""
    call = _native_call(generate("uniform", 4, 9, 0).problem, lanes=2)
    setattr(call, name, bad(getattr(call, name)))
    with pytest.raises((ValueError, BufferError), match=says):
        call.run()


@needs_c
def test_the_c_kernel_refuses_read_only_outputs() -> None:
    call = _native_call(generate("uniform", 4, 9, 0).problem)
    call.raw.flags.writeable = False
    with pytest.raises((ValueError, BufferError)):
        call.run()


@needs_c
def test_the_c_kernel_never_fills_an_agent_without_room() -> None:
    """Called directly with finite bids for an agent of capacity 0 (the Python side always gives it
    -inf), the kernel still gives it no task and writes nothing outside the paths buffer: the other
    agents' paths are those of a run where its bids are -inf."""
    p = generate("uniform", 4, 9, 0).problem
    call = _native_call(p, lanes=4)
    call.capacity = call.capacity.copy()
    call.capacity[3] = 0  # the last agent: its paths region is empty and ends the buffer
    room = int(np.clip(call.capacity, 0, p.n_tasks).sum())
    call.paths, call.plen = np.full(4 * room, -7, dtype=np.int64), np.empty(16, dtype=np.int64)
    want = dataclasses.replace(call, **{k: v.copy() for k, v in vars(call).items() if isinstance(v, np.ndarray)})
    want.raw[:, 3, :] = -np.inf
    call.run()
    want.run()
    assert call.plen.reshape(4, 4)[:, 3].tolist() == [0, 0, 0, 0]
    assert call.plen.tolist() == want.plen.tolist() and call.paths.tolist() == want.paths.tolist()
    assert call.plen.reshape(4, 4).sum() > 0


floats = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, -1.0, 1e-9, 5.0])


@needs_c
@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(1, 5), m=st.integers(1, 12), lanes=st.integers(0, 4))
def test_the_c_kernel_survives_any_numbers(data, n: int, m: int, lanes: int) -> None:
    """Whatever the numbers (NaN, infinities, negative distances or capacities), the kernel ends
    and its paths are well formed: each agent within its room, each task at most once per lane."""

    def arr(*shape: int) -> np.ndarray:
        size = int(np.prod(shape))
        return np.array(data.draw(st.lists(floats, min_size=size, max_size=size)), dtype=float).reshape(shape)

    cap = np.array(data.draw(st.lists(st.integers(-2, 15), min_size=n, max_size=n)), dtype=np.int64)
    room = np.clip(cap, 0, m)
    codes = np.array(data.draw(st.lists(st.integers(1, 4), min_size=lanes, max_size=lanes)), dtype=np.int64)
    flat, plen = np.full(lanes * int(room.sum()), -1, dtype=np.int64), np.full(lanes * n, -1, dtype=np.int64)
    NativeCall(
        n=n, m=m, eps=1e-9, codes=codes, dist_st=arr(n, m), dist_te=arr(n, m), dist_tt=arr(m, m),
        row0=arr(n, m), gain=arr(n, m), dist_se=arr(n), energy=arr(n), epd=arr(n), capacity=cap,
        has_end=np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=np.uint8),
        raw=arr(lanes, n, m), paths=flat, plen=plen,
    ).run()  # fmt: skip
    starts = np.concatenate(([0], np.cumsum(room)[:-1]))
    for lane in range(lanes):
        lens = plen[lane * n : (lane + 1) * n]
        assert ((lens >= 0) & (lens <= room)).all()
        got = flat[lane * int(room.sum()) :][: int(room.sum())]
        tasks = [int(t) for s, k in zip(starts, lens) for t in got[s : s + k]]
        assert len(tasks) == len(set(tasks)) and all(0 <= t < m for t in tasks)
