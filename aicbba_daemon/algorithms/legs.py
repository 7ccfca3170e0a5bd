"""Distances along agents' routes, and the insertion tables of a path, for the improvement phase.

A route's stops are task indices, :data:`START` and :data:`END`; :func:`leg` gives their
distances for any agent (``END`` is zero distance from every task of an open path);
:func:`detours` gives the extra distance of inserting every task on every edge of a path, and
:func:`insertion` the least of them (docs/algorithms.md, "The improvement phase").
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_length

START, END = -1, -2


_MATRICES: OrderedDict[int, tuple[Problem, np.ndarray, np.ndarray]] = OrderedDict()
_SYMMETRIC: OrderedDict[int, tuple[Problem, bool]] = OrderedDict()


def _stop_matrix(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Distances between all stops of all agents, ``(M + 2N)^2``: tasks ``0..M-1``, agent ``i``'s
    start ``M + i`` and end ``M + N + i`` (rows and columns that no route uses are 0); and each
    agent's column of every stop, ``(N, M + 2)``: ``col[i, j] = j`` for a task, and at ``-1``
    (:data:`START`) and ``-2`` (:data:`END`, numpy's indices from the end) its start and end."""
    key = id(problem)
    last = _MATRICES.get(key)
    if last is not None and last[0] is problem:
        return last[1], last[2]
    m, n = problem.n_tasks, problem.n_agents
    out = np.zeros((m + 2 * n, m + 2 * n))
    out[:m, :m] = problem.dist_tt
    out[m : m + n, :m] = problem.dist_st
    out[:m, m + n :] = problem.dist_te.T
    out[np.arange(m, m + n), np.arange(m + n, m + 2 * n)] = problem.dist_se
    col = np.empty((n, m + 2), dtype=np.int64)
    col[:, :m] = np.arange(m)
    col[:, START], col[:, END] = m + np.arange(n), m + n + np.arange(n)
    _MATRICES[key] = (problem, out, col)
    while len(_MATRICES) > 4:
        _MATRICES.popitem(last=False)
    return out, col


def _symmetric(problem: Problem) -> bool:
    """Whether the task distances are symmetric (checked once per problem)."""
    key = id(problem)
    last = _SYMMETRIC.get(key)
    if last is None or last[0] is not problem:
        last = (problem, bool(np.array_equal(problem.dist_tt, problem.dist_tt.T)))
        _SYMMETRIC[key] = last
        while len(_SYMMETRIC) > 4:
            _SYMMETRIC.popitem(last=False)
    return last[1]


def leg(problem: Problem, i: np.ndarray | int, x: np.ndarray | int, y: np.ndarray | int) -> np.ndarray:
    """Distances from stops ``x`` to stops ``y`` of agent(s) ``i`` (all broadcast together)."""
    out, col = _stop_matrix(problem)
    if isinstance(i, (int, np.integer)):  # one agent: its row of columns, then plain gathers
        c = col[i]
        return out[c[x], c[y]]
    return out[col[i, x], col[i, y]]


def stops(path: Sequence[int]) -> np.ndarray:
    """``[START, *path, END]``."""
    out = np.empty(len(path) + 2, dtype=np.int64)
    out[0], out[-1] = START, END
    out[1:-1] = path
    return out


def owners(problem: Problem, paths: Sequence[Sequence[int]]) -> np.ndarray:
    """``owner[j]``: the agent whose path holds task ``j``, or -1."""
    owner = np.full(problem.n_tasks, -1, dtype=np.int64)
    for i, path in enumerate(paths):
        owner[list(path)] = i
    return owner


def fits(problem: Problem, i: int, length: float, extra: np.ndarray) -> np.ndarray:
    """Whether agent ``i``'s path of ``length`` still fits its budget ``extra`` longer."""
    return problem.epd[i] * (length + extra) <= problem.energy[i] * (1 + ENERGY_RTOL) + 1e-9


def stop_rows(problem: Problem, i: int, s: np.ndarray, cols: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(len(s), M)`` twice: the distances from each stop ``s`` of agent ``i`` to every task, and
    from every task to each stop (rows of the task distances, and the agent's start and end
    rows): row reads, cheaper than :func:`leg`'s gathers on large problems, and the same numbers.
    The two are one array when the task distances are symmetric (as positions make them).
    ``cols``: only these tasks' columns, ``(len(s), len(cols))``."""
    task = s >= 0
    c = slice(None) if cols is None else cols
    out = np.empty((len(s), problem.n_tasks if cols is None else len(cols)))
    out[task] = problem.dist_tt[s[task]] if cols is None else problem.dist_tt[np.ix_(s[task], cols)]
    out[s == START] = problem.dist_st[i, c]
    out[s == END] = problem.dist_te[i, c]
    if _symmetric(problem):
        return out, out
    into = out.copy()
    into[task] = problem.dist_tt[c, s[task]].T if cols is None else problem.dist_tt[np.ix_(cols, s[task])].T
    return out, into


def detours(problem: Problem, i: int, path: Sequence[int]) -> np.ndarray:
    """``(k + 1, M)``: agent ``i``'s extra distance to insert each task on each edge of ``path``."""
    s = stops(path)
    out, into = stop_rows(problem, i, s)
    return out[:-1] + into[1:] - leg(problem, i, s[:-1], s[1:])[:, None]


def grown(problem: Problem, i: int, path: Sequence[int], raw: np.ndarray, at: int, j: int) -> np.ndarray:
    """The :func:`detours` of ``path`` with task ``j`` inserted at index ``at``, from ``path``'s
    ``raw`` ones: only the edge ``j`` splits changes, into two."""
    s = stops(path)
    u, v = s[at], s[at + 1]
    (ru, rj, _), (_, tj, tv) = stop_rows(problem, i, np.array([u, j, v]))
    before = ru + tj - leg(problem, i, u, j)
    after = rj + tv - leg(problem, i, j, v)
    return np.concatenate([raw[:at], before[None, :], after[None, :], raw[at + 1 :]])


def insertion(
    problem: Problem, i: int, path: Sequence[int], raw: np.ndarray | None = None, length: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """For every task, agent ``i``'s least extra distance to insert it into ``path`` and where
    (the index it would take); ``inf`` where it may not (capability, capacity, budget, held).
    ``raw``: the path's :func:`detours`, ``length`` its length, when known."""
    detour = detours(problem, i, path) if raw is None else raw
    pos = np.argmin(detour, axis=0)
    best = detour.min(axis=0)  # the same numbers as detour[pos, tasks]
    length = path_length(problem, i, path) if length is None else length
    ok = problem.eligible[i] & (len(path) < problem.capacity[i]) & fits(problem, i, length, best)
    ok[list(path)] = False
    return np.where(ok, best, np.inf), pos


def place(problem: Problem, i: int, path: Sequence[int], j: int) -> int:
    """Where task ``j`` costs agent ``i`` least to insert into ``path``: :func:`insertion`'s index
    for ``j``, from ``j``'s column of the detours alone (the same numbers)."""
    s = stops(path)
    out, into = stop_rows(problem, i, s, np.array([j]))
    return int(np.argmin(out[:-1, 0] + into[1:, 0] - leg(problem, i, s[:-1], s[1:])))


#: Whether an exchanged task may go anywhere in its new path (else only in the other's place).
ANYWHERE = True


def without(
    problem: Problem, i: int, path: Sequence[int], d: np.ndarray, cand: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(k, C)``: agent ``i``'s least extra distance to insert each task of ``cand`` into
    ``path`` once its ``t``-th task is gone, and the edge of ``path`` it takes there (``-1``: in
    the gone task's place). ``d``: ``(k + 1, C)``, the candidates' detours on each edge of
    ``path`` (:func:`detours`)."""
    k, s = len(path), stops(path)
    best, edge = np.full((k, len(cand)), np.inf), np.full((k, len(cand)), -1)
    if ANYWHERE:
        order = np.argsort(d, axis=0, kind="stable")[:3]  # the three cheapest edges per candidate
        t = np.arange(1, k + 1)[:, None]  # the gone task's stop; it touches edges t - 1 and t
        for r in range(min(3, k + 1)):
            e = order[r][None, :]
            free = (e != t - 1) & (e != t) & np.isinf(best)
            best = np.where(free, d[order[r], np.arange(len(cand))][None, :], best)
            edge = np.where(free, e, edge)
    prev, nxt = s[:-2][:, None], s[2:][:, None]
    bridge = leg(problem, i, prev, cand[None, :]) + leg(problem, i, cand[None, :], nxt) - leg(problem, i, prev, nxt)
    return np.minimum(best, bridge), np.where(bridge <= best, -1, edge)


def saved(problem: Problem, i: int, path: Sequence[int]) -> np.ndarray:
    """``(k,)``: how much shorter agent ``i``'s path gets without each of its tasks."""
    s = stops(path)
    cur = s[1:-1]
    return leg(problem, i, s[:-2], cur) + leg(problem, i, cur, s[2:]) - leg(problem, i, s[:-2], s[2:])


class Own:
    """Agent ``i``'s tables of its own ``path``, each computed when first asked for: its
    :func:`detours` (``raw``) and length, its first :func:`insertion` step, :func:`saved`, and
    :func:`without` by columns. One serves every bid kind of a bid; the memo (``memo.py``) keeps
    it while the path is the same, so a later round computes only the columns new to it."""

    def __init__(self, problem: Problem, i: int, path: Sequence[int], raw: np.ndarray | None = None) -> None:
        self.problem, self.i, self.path = problem, i, tuple(int(t) for t in path)
        self.raw = detours(problem, i, self.path) if raw is None else raw
        self.length = path_length(problem, i, self.path)
        self._first: tuple[np.ndarray, np.ndarray] | None = None
        self._saved: np.ndarray | None = None
        self._done = np.zeros(problem.n_tasks, dtype=bool)
        self._cost = np.empty((len(self.path), problem.n_tasks))
        self._edge = np.empty((len(self.path), problem.n_tasks), dtype=np.int64)

    def first(self) -> tuple[np.ndarray, np.ndarray]:
        """``insertion(problem, i, path, raw, length)``."""
        if self._first is None:
            self._first = insertion(self.problem, self.i, list(self.path), self.raw, self.length)
        return self._first

    def saved(self) -> np.ndarray:
        """:func:`saved` of the path."""
        if self._saved is None:
            self._saved = saved(self.problem, self.i, self.path)
        return self._saved

    def without(self, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``without(problem, i, path, raw[:, cand], cand)``: each column on its own, so each is
        computed once."""
        miss = cand[~self._done[cand]]
        if len(miss):
            self._cost[:, miss], self._edge[:, miss] = without(self.problem, self.i, self.path, self.raw[:, miss], miss)
            self._done[miss] = True
        return self._cost[:, cand], self._edge[:, cand]
