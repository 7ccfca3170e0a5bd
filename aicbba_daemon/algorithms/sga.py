"""Sequential greedy assignment (SGA), the centralised reference of Choi, Brunet, How 2009 (Section IV).

Repeatedly give the (agent, task) pair with the highest bid over all agents, given the paths built
so far, to that agent at its best insertion position; stop when no pair has a positive bid. Ties
go to the lower agent index, then the lower task index, as in CBBA. With DMG scores CBBA reaches
exactly this assignment (Theorem 1). It is the ``greedy`` baseline (:func:`solve_greedy`) and the
learned selector's four rollouts (:func:`sga_scores`, bit for bit ``sum(core.scoring.path_score)``).

One algorithm, two kernels with the same paths: ``_sga.c`` (``NATIVE``), which setup.py builds
when a C compiler is there and which runs every heuristic of a call in one C call, and the
numpy kernel of :mod:`.sga_numpy` where it was not built (about six times slower; it says so
once per process in a warning). Both start from what does not depend on the heuristic,
computed once (:class:`SgaSetup`): every agent's first detour row ``dist_st + dist_te -
dist_se`` as one (N, M) array and its energy, and the rewards with ``-inf`` where an agent may
never bid. A path's score is summed in Python floats while the path is shorter than numpy's
pairwise summation block (8), which numpy sums in the same order; longer paths go to
``path_score``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import ModuleType

import numpy as np

from ..core.catalog import HEURISTICS
from ..core.heuristics import EPS, check_heuristic
from ..core.model import Problem
from ..core.scoring import path_score
from . import sga_numpy

NATIVE: ModuleType | None
try:  # built by setup.py when a C compiler is there
    from . import _sga as NATIVE
except ImportError:  # pragma: no cover - the numpy kernel assigns the same paths
    NATIVE = None

log = logging.getLogger(__name__)
_warned = False

#: numpy sums fewer than this many floats one after the other (its pairwise block is 8 wide).
SEQUENTIAL_SUM = 8
NEG = -np.inf
#: The C kernel's heuristic codes.
CODES = {"H1": 1, "H2": 2, "H3": 3, "H4": 4}


@dataclass(frozen=True)
class SgaSetup:
    """The heuristic-independent start of SGA, shared by the rollouts of every heuristic.

    ``row0[i]``: agent i's detour row with an empty path; ``de0 = row0 * epd`` its energy;
    ``gain``: the rewards, ``-inf`` where agent i may never bid (not eligible, capacity 0);
    ``left0[i]``: the energy left with an empty path (``inf`` without a budget).
    """

    problem: Problem
    row0: np.ndarray
    de0: np.ndarray
    gain: np.ndarray
    left0: np.ndarray

    @classmethod
    def of(cls, problem: Problem) -> SgaSetup:
        p = problem
        row0 = (p.dist_st + p.dist_te) - p.dist_se[:, None]  # open paths: dist_te = dist_se = 0
        ok = p.eligible & (p.capacity >= 1)[:, None]
        return cls(
            problem=p,
            row0=row0,
            de0=row0 * p.epd[:, None],
            gain=np.where(ok, p.reward[None, :], NEG),
            left0=p.energy - p.epd * p.dist_se,
        )

    def scores(self, heuristic: str) -> np.ndarray:
        """(N, M) raw scores with empty paths, ``-inf`` where no bid is possible."""
        de0, gain = self.de0, self.gain
        if heuristic == "H1":
            c = gain - de0
        elif heuristic == "H2":
            c = gain.copy()
        elif heuristic == "H3":
            c = gain / np.maximum(de0, EPS)
        else:
            denom = np.where(np.isinf(self.left0), 1.0, np.maximum(self.left0, EPS))
            c = (gain - de0) / denom[:, None]
        c[de0 > self.left0[:, None]] = NEG
        return c


def kernel_name() -> str:
    """``"c"`` when the rollouts run on ``_sga.c``, ``"numpy"`` when it was not built."""
    return "numpy" if NATIVE is None else "c"


def sga_paths(problem: Problem, heuristic: str, setup: SgaSetup | None = None) -> list[list[int]]:
    """SGA paths (task indices in execution order, one list per agent) under ``heuristic``."""
    check_heuristic(heuristic)
    if not (problem.n_tasks and problem.n_agents):
        return [[] for _ in range(problem.n_agents)]
    return _paths_of(setup or SgaSetup.of(problem), [heuristic])[0]


def solve_greedy(problem: Problem, heuristic: str) -> list[list[int]]:
    """The ``greedy`` baseline: SGA paths (task indices in execution order, one list per agent)."""
    return sga_paths(problem, heuristic)


def _paths_of(setup: SgaSetup, heuristics: Sequence[str]) -> list[list[list[int]]]:
    """Each heuristic's SGA paths: in one call of the C kernel when it is built, else numpy's."""
    p = setup.problem
    if NATIVE is None:
        _warn_slow()
        out = []
        for h in heuristics:
            paths: list[list[int]] = [[] for _ in range(p.n_agents)]
            sga_numpy.run(p, setup.scores(h), setup.gain, setup.row0, h, paths)
            out.append(paths)
        return out
    call = NativeCall.of(setup, heuristics)
    call.run()
    n, lanes = p.n_agents, len(heuristics)
    starts = np.concatenate(([0], np.cumsum(np.clip(p.capacity, 0, p.n_tasks))[:-1])).tolist()
    lanes_flat, lens = call.paths.reshape(lanes, -1).tolist(), call.plen.reshape(lanes, n).tolist()
    return [[lf[s : s + k] for s, k in zip(starts, ln)] for lf, ln in zip(lanes_flat, lens)]


def _warn_slow() -> None:
    global _warned
    if not _warned:
        _warned = True
        log.warning(
            "the SGA runs on its numpy kernel, about 6x slower than C: _sga.c was not built when aicbba "
            "was installed (reinstall with a C compiler and the Python headers)"
        )


@dataclass
class NativeCall:
    """The arguments of ``_sga.run`` by name, in its order, the outputs last: ``raw`` (each
    heuristic's scores with empty paths, overwritten), ``paths`` (room for min(capacity, M) tasks
    per agent and heuristic) and ``plen`` (each path's length). Buffer types: see ``_sga.pyi``."""

    n: int
    m: int
    eps: float
    codes: np.ndarray
    dist_st: np.ndarray
    dist_te: np.ndarray
    dist_tt: np.ndarray
    row0: np.ndarray
    gain: np.ndarray
    dist_se: np.ndarray
    energy: np.ndarray
    epd: np.ndarray
    capacity: np.ndarray
    has_end: np.ndarray
    raw: np.ndarray
    paths: np.ndarray
    plen: np.ndarray

    @classmethod
    def of(cls, setup: SgaSetup, heuristics: Sequence[str]) -> NativeCall:
        """The call for these rollouts, with fresh output buffers."""
        p = setup.problem
        n, m, lanes = p.n_agents, p.n_tasks, len(heuristics)
        room = int(np.clip(p.capacity, 0, m).sum())
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        return cls(
            n=n,
            m=m,
            eps=EPS,
            codes=np.array([CODES[h] for h in heuristics], dtype=np.int64),
            dist_st=f64(p.dist_st),
            dist_te=f64(p.dist_te),
            dist_tt=f64(p.dist_tt),
            row0=f64(setup.row0),
            gain=f64(setup.gain),
            dist_se=f64(p.dist_se),
            energy=f64(p.energy),
            epd=f64(p.epd),
            capacity=np.ascontiguousarray(p.capacity, dtype=np.int64),
            has_end=np.ascontiguousarray(p.has_end, dtype=np.uint8),
            raw=np.stack([setup.scores(h) for h in heuristics]),
            paths=np.empty(lanes * room, dtype=np.int64),
            plen=np.empty(lanes * n, dtype=np.int64),
        )

    def run(self) -> None:
        """Run the C kernel on these buffers (it fills ``paths`` and ``plen``)."""
        assert NATIVE is not None, "the C kernel is not built"
        NATIVE.run(*(getattr(self, f.name) for f in fields(self)))


def sga_scores(problem: Problem, heuristics: Sequence[str] = HEURISTICS) -> np.ndarray:
    """The real score of each heuristic's SGA (``sum(path_score)``, bit for bit), in order.

    With every budget unlimited H4 equals H1 (``core.heuristics``), so its rollout is reused.
    """
    keys = ["H1" if h == "H4" and not np.isfinite(problem.energy).any() else h for h in heuristics]
    todo = list(dict.fromkeys(keys))
    for h in todo:
        check_heuristic(h)
    if problem.n_tasks and problem.n_agents:
        runs = _paths_of(SgaSetup.of(problem), todo)
    else:
        runs = [[[] for _ in range(problem.n_agents)]] * len(todo)
    done = {h: paths_score(problem, paths) for h, paths in zip(todo, runs)}
    return np.array([done[k] for k in keys], dtype=float)


def paths_score(problem: Problem, paths: Sequence[Sequence[int]]) -> float:
    """``sum(path_score(problem, i, path) for i, path in enumerate(paths))``, the same bits."""
    p = problem
    rewards, item = p.reward.tolist(), p.dist_tt.item
    total = 0.0
    for i, path in enumerate(paths):
        k = len(path)
        if k >= SEQUENTIAL_SUM:
            total += path_score(p, i, path)
            continue
        epd = float(p.epd[i])
        if not k:
            total += 0.0 - epd * float(p.dist_se[i])
            continue
        reward = legs = 0.0
        for j in path:
            reward += rewards[j]
        for a, b in zip(path, path[1:]):
            legs += item(a, b)
        length = (p.dist_st.item(i, path[0]) + legs) + p.dist_te.item(i, path[-1])
        total += reward - epd * length
    return total
