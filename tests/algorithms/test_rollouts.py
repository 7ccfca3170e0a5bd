"""The selector's SGA rollouts equal the straightforward SGA, bit for bit, in both kernels.

The reference here recomputes every agent's whole detour matrix at every step and picks the
best (agent, task) pair by a plain scan, with the Planner's arithmetic (the same float operations
in the same order), so each kernel (the C one, ``_sga.c``, and the numpy one it falls back to)
must assign the very same paths, ties included, and its scores must equal ``sum(path_score)``
exactly.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.algorithms import rollouts
from aicbba_daemon.algorithms.greedy import solve_greedy
from aicbba_daemon.algorithms.rollouts import paths_score, sga_paths, sga_scores
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.heuristics import HEURISTICS, bid_scores
from aicbba_daemon.core.model import Problem, Scenario
from aicbba_daemon.core.scoring import path_score
from aicbba_daemon.core.validate import scenario_from_dict

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
KERNELS = ["c", "numpy"]


@contextmanager
def kernel(name: str, full_min: bool = True, flat: bool = True) -> Iterator[None]:
    """Run the rollouts on one kernel; for numpy, with one way of updating the least detours (one
    min over all rows, or folding in the two new rows) and of finding each step's winner (one
    argmax over all scores, or cached per agent)."""
    with pytest.MonkeyPatch.context() as mp:
        if name == "numpy":
            mp.setattr(rollouts, "NATIVE", None)
            mp.setattr(rollouts, "FULL_MIN_SIZE", 10**9 if full_min else 0)
            mp.setattr(rollouts, "FLAT_ARGMAX_SIZE", 10**9 if flat else 0)
        else:
            assert rollouts.NATIVE is not None, "the C kernel is not built: pip install -e . needs a C compiler"
        yield


def test_the_c_kernel_is_built() -> None:
    """setup.py builds _sga.c; without a compiler the build goes on and the numpy kernel runs, so
    only this test says the fast one is missing."""
    assert rollouts.NATIVE is not None, "the C kernel is not built: pip install -e . needs a C compiler"


def _detours(p: Problem, i: int, path: list[int]) -> np.ndarray:
    """(len(path)+1, M): row n is the extra distance of visiting each task between stops n-1 and n."""
    out = []
    for n in range(len(path) + 1):
        from_prev = p.dist_st[i] if n == 0 else p.dist_tt[path[n - 1]]
        if n < len(path):
            direct = p.dist_st[i, path[n]] if n == 0 else p.dist_tt[path[n - 1], path[n]]
            out.append(from_prev + p.dist_tt[path[n]] - float(direct))
        elif p.has_end[i]:
            direct = p.dist_se[i] if n == 0 else p.dist_te[i, path[n - 1]]
            out.append(from_prev + p.dist_te[i] - float(direct))
        else:
            out.append(from_prev.copy())
    return np.array(out)


def reference_sga(p: Problem, heuristic: str) -> list[list[int]]:
    """SGA by the book: every step scans every agent's scores, recomputed from its whole path."""
    paths: list[list[int]] = [[] for _ in range(p.n_agents)]
    length = [float(d) for d in p.dist_se]
    free = np.ones(p.n_tasks, dtype=bool)
    while p.n_tasks:
        best = (0.0, -1, -1, -1)
        for i, path in enumerate(paths):
            if len(path) >= p.capacity[i]:
                continue
            det = _detours(p, i, path)
            d_energy = det.min(axis=0) * float(p.epd[i])
            left = float(p.energy[i]) - float(p.epd[i]) * length[i]
            ok = free & p.eligible[i] & (d_energy <= left if np.isfinite(p.energy[i]) else True)
            c = bid_scores(heuristic, p.reward, d_energy, left)
            for j in np.flatnonzero(ok):
                if c[j] > best[0]:  # strict: the lowest agent, then task, keeps a tie
                    best = (float(c[j]), i, int(j), int(det[:, j].argmin()))
        _, i, j, pos = best
        if i < 0:
            return paths
        length[i] += float(_detours(p, i, paths[i])[pos, j])
        paths[i].insert(pos, j)
        free[j] = False
    return paths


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


def _native_args(p: Problem, lanes: int = 1) -> list:
    """A valid argument list of ``_sga.run`` for ``p`` and H1..H``lanes``, as the rollouts pass it."""
    return rollouts._native_args(rollouts.SgaSetup.of(p), HEURISTICS[:lanes])


@pytest.mark.parametrize(
    ("at", "bad", "says"),
    [
        (6, lambda a: a.astype(np.float32), "dist_tt"),  # the wrong type
        (6, lambda a: a[:-1], "dist_tt"),  # too short
        (14, lambda a: a[:, :-1], "raw"),  # not contiguous
        (15, lambda a: a[1:], "paths"),  # no room for every path
        (16, lambda a: a.astype(np.int32), "plen"),
        (3, lambda a: a + 4, "heuristic code"),
    ],
)
def test_the_c_kernel_refuses_a_malformed_buffer(at: int, bad, says: str) -> None:
    """Every buffer's type, length and layout is checked in C before a single write."""
    assert rollouts.NATIVE is not None
    args = _native_args(generate("uniform", 4, 9, 0).problem, lanes=2)
    args[at] = bad(args[at])
    with pytest.raises((ValueError, BufferError), match=None if at == 14 else says):
        rollouts.NATIVE.run(*args)


def test_the_c_kernel_refuses_read_only_outputs() -> None:
    assert rollouts.NATIVE is not None
    args = _native_args(generate("uniform", 4, 9, 0).problem)
    args[14].flags.writeable = False
    with pytest.raises((ValueError, BufferError)):
        rollouts.NATIVE.run(*args)


def test_the_c_kernel_never_fills_an_agent_without_room() -> None:
    """Called directly with finite bids for an agent of capacity 0 (the Python side always gives it
    -inf), the kernel still gives it no task and writes nothing outside the paths buffer: the other
    agents' paths are those of a run where its bids are -inf."""
    assert rollouts.NATIVE is not None
    p = generate("uniform", 4, 9, 0).problem
    args = _native_args(p, lanes=4)
    args[12] = args[12].copy()
    args[12][3] = 0  # the last agent: its paths region is empty and ends the buffer
    room = int(np.clip(args[12], 0, p.n_tasks).sum())
    args[15], args[16] = np.full(4 * room, -7, dtype=np.int64), np.empty(16, dtype=np.int64)
    want = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    want[14][:, 3, :] = -np.inf
    rollouts.NATIVE.run(*args)
    rollouts.NATIVE.run(*want)
    assert args[16].reshape(4, 4)[:, 3].tolist() == [0, 0, 0, 0]
    assert args[16].tolist() == want[16].tolist() and args[15].tolist() == want[15].tolist()
    assert args[16].reshape(4, 4).sum() > 0


floats = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, -1.0, 1e-9, 5.0])


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(1, 5), m=st.integers(1, 12), lanes=st.integers(0, 4))
def test_the_c_kernel_survives_any_numbers(data, n: int, m: int, lanes: int) -> None:
    """Whatever the numbers (NaN, infinities, negative distances or capacities), the kernel ends
    and its paths are well formed: each agent within its room, each task at most once per lane."""
    assert rollouts.NATIVE is not None

    def arr(*shape: int) -> np.ndarray:
        size = int(np.prod(shape))
        return np.array(data.draw(st.lists(floats, min_size=size, max_size=size)), dtype=float).reshape(shape)

    cap = np.array(data.draw(st.lists(st.integers(-2, 15), min_size=n, max_size=n)), dtype=np.int64)
    room = np.clip(cap, 0, m)
    codes = np.array(data.draw(st.lists(st.integers(1, 4), min_size=lanes, max_size=lanes)), dtype=np.int64)
    flat, plen = np.full(lanes * int(room.sum()), -1, dtype=np.int64), np.full(lanes * n, -1, dtype=np.int64)
    rollouts.NATIVE.run(
        n, m, 1e-9, codes, arr(n, m), arr(n, m), arr(m, m), arr(n, m), arr(n, m), arr(n), arr(n), arr(n),
        cap, np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=np.uint8),
        arr(lanes, n, m), flat, plen,
    )  # fmt: skip
    starts = np.concatenate(([0], np.cumsum(room)[:-1]))
    for lane in range(lanes):
        lens = plen[lane * n : (lane + 1) * n]
        assert ((lens >= 0) & (lens <= room)).all()
        got = flat[lane * int(room.sum()) :][: int(room.sum())]
        tasks = [int(t) for s, k in zip(starts, lens) for t in got[s : s + k]]
        assert len(tasks) == len(set(tasks)) and all(0 <= t < m for t in tasks)
