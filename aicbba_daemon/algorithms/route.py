"""One agent's route, re-sequenced: the same tasks in a shorter order (exact, 2-opt, or-opt).

A route is agent ``i``'s path with its fixed ends: ``start -> t1 -> ... -> tk (-> end)``. Its
stops are numbered ``0`` (the start), ``1..k`` (the tasks) and ``k + 1`` (the end, zero distance
from every task of an open path), in a small ``(k + 2) x (k + 2)`` distance matrix. A shorter
order of the same tasks keeps the capacity and the capability and uses less energy, so every
step here keeps a feasible path feasible and never lowers its score (docs/formats.md, "The
problem").

- **exact**: every order, for paths of at most :data:`EXACT_MAX` tasks (``k!`` orders at once);
- **2-opt**: reverse the segment whose reversal shortens the route most, until none does;
- **or-opt**: move a segment of 1 to 3 tasks (either way round) to the place where it shortens
  the route most, until none does; 2-opt and or-opt alternate until neither finds a gain.

Each pass evaluates all its candidate moves as one numpy expression and applies the best.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from ..core.model import Problem

#: Paths of at most this many tasks are ordered exactly (7! = 5040 orders).
EXACT_MAX = 7
#: Least shortening a move must bring (distance units): ends the search on float noise.
EPS = 1e-9
#: Longest segment or-opt moves.
OR_OPT_MAX = 3


def stop_matrix(problem: Problem, i: int, path: Sequence[int]) -> np.ndarray:
    """Distances between agent ``i``'s stops: ``[start, *path, end]``."""
    p = np.asarray(path, dtype=np.int64)
    k = len(p)
    d = np.zeros((k + 2, k + 2))
    d[1 : k + 1, 1 : k + 1] = problem.dist_tt[np.ix_(p, p)]
    d[0, 1 : k + 1] = problem.dist_st[i, p]
    d[1 : k + 1, k + 1] = problem.dist_te[i, p]
    d[0, k + 1] = problem.dist_se[i]
    return d


def _length(d: np.ndarray, order: np.ndarray) -> float:
    return float(d[order[:-1], order[1:]].sum())


@lru_cache(maxsize=EXACT_MAX + 1)
def _orders(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every route of ``k`` tasks (``start, *order, end``), and each route's legs (from, to)."""
    flat = itertools.chain.from_iterable(itertools.permutations(range(1, k + 1)))
    perms = np.fromiter(flat, dtype=np.int64, count=math.factorial(k) * k).reshape(-1, k)
    full = np.hstack([np.zeros((len(perms), 1), np.int64), perms, np.full((len(perms), 1), k + 1)])
    return full, full[:, :-1].copy(), full[:, 1:].copy()


def warm() -> None:
    """Build the exact orders' tables now (every route of 1 to :data:`EXACT_MAX` tasks: 2.2 ms in
    all, measured here), so that a daemon's first improvement phase does not pay them while every
    agent of the swarm waits for its first bid."""
    for k in range(1, EXACT_MAX + 1):
        _orders(k)


def _exact(d: np.ndarray) -> np.ndarray:
    k = d.shape[0] - 2
    full, src, dst = _orders(k)
    lengths = d[src, dst].sum(axis=1)
    best = int(np.argmin(lengths))
    ident = np.arange(k + 2)
    return full[best] if lengths[best] < _length(d, ident) - EPS else ident


@lru_cache(maxsize=256)
def _reversals(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The segment reversals of a route of ``n`` stops: reverse ``order[a+1 .. b]``."""
    a, b = np.triu_indices(n - 1, k=1)  # edges a->a+1 and b->b+1 change
    keep = (a + 1 < b) & (b < n - 1)
    return a[keep], b[keep]


def _two_opt_pass(d: np.ndarray, order: np.ndarray) -> bool:
    """Apply the best segment reversal of ``order`` (in place); whether one shortened it."""
    a, b = _reversals(len(order))
    if not len(a):
        return False
    oa, oa1, ob, ob1 = order[a], order[a + 1], order[b], order[b + 1]
    gain = d[oa, oa1] + d[ob, ob1] - d[oa, ob] - d[oa1, ob1]
    # the reversed interior runs the other way: task-to-task distances are symmetric
    best = int(np.argmax(gain))
    if gain[best] <= EPS:
        return False
    lo, hi = int(a[best]) + 1, int(b[best])
    order[lo : hi + 1] = order[lo : hi + 1][::-1].copy()
    return True


@lru_cache(maxsize=256)
def _shifts(n: int, seg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For segments of ``seg`` tasks of a route of ``n`` stops: their first stops ``s``, the edges
    ``p`` they may move to, and which edges are their own (``inside``)."""
    s = np.arange(1, n - seg)  # segment order[s .. s+seg-1], tasks only
    p = np.arange(n - 1)  # insert between order[p] and order[p+1], for p outside [s-1, s+seg-1]
    inside = (p[None, :] >= (s - 1)[:, None]) & (p[None, :] <= (s + seg - 1)[:, None])
    return s, p, inside


def _or_opt_pass(d: np.ndarray, order: np.ndarray) -> np.ndarray | None:
    """The route with the best segment move applied, or None when no move shortens it."""
    n = len(order)
    best_gain, best = EPS, None
    u, v = order[:-1][None, :], order[1:][None, :]
    base = d[u, v]
    for seg in range(1, min(OR_OPT_MAX, n - 2) + 1):
        s, p, inside = _shifts(n, seg)
        first, last = order[s][:, None], order[s + seg - 1][:, None]
        before, after = order[s - 1], order[s + seg]
        removed = (d[before, first[:, 0]] + d[last[:, 0], after] - d[before, after])[:, None]
        for cost, flip in ((d[u, first] + d[last, v] - base, False), (d[u, last] + d[first, v] - base, True)):
            gain = np.where(inside, -np.inf, removed - cost)
            r, c = np.unravel_index(int(np.argmax(gain)), gain.shape)
            if gain[r, c] > best_gain:
                best_gain, best = float(gain[r, c]), (int(s[r]), seg, int(p[c]), flip)
    if best is None:
        return None
    start, seg, at, flip = best
    piece = order[start : start + seg][::-1] if flip else order[start : start + seg]
    rest = np.concatenate([order[:start], order[start + seg :]])
    at_rest = at if at < start else at - seg  # the edge index once the segment is out
    return np.concatenate([rest[: at_rest + 1], piece, rest[at_rest + 1 :]])


def resequence(problem: Problem, i: int, path: Sequence[int]) -> list[int]:
    """Agent ``i``'s tasks in a shortest order found (exact up to :data:`EXACT_MAX` tasks, else
    2-opt and or-opt to a local optimum); never longer than ``path``. Deterministic."""
    k = len(path)
    if k < 2:
        return list(path)
    d = stop_matrix(problem, i, path)
    if k <= EXACT_MAX:
        order = _exact(d)
    else:
        order = np.arange(k + 2)
        while True:
            moved = False
            while _two_opt_pass(d, order):
                moved = True
            shifted = _or_opt_pass(d, order)
            if shifted is not None:
                order, moved = shifted, True
            if not moved:
                break
    return [int(path[s - 1]) for s in order[1:-1]]
