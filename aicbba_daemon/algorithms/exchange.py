"""The exchange bids of the improvement phase (``improve.py``, ``moves.py``): a task for a task,
each inserted where it costs least once the other is gone, not only in the other's place.

- **replacement**: a task of the pool or of another agent (who loses its holding value and may
  refill from the pool, :data:`REFILL_REPLACE`) for an own task, which returns to the pool;
- **swap** (SWAP*, after Vidal 2022, "Hybrid genetic search for the CVRP", as PyVRP's local
  search has it): one own task for one of another agent's, each inserted at its best place in
  the other's path without the task it leaves.

The best place once a task is gone (:func:`without`) is one of the three cheapest edges of the
whole path that the task does not touch, or the task's own place (the edge that bridges it):
the removal of one task changes only the two edges it touches.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL
from . import legs
from .legs import Own, fits, leg, place, stops
from .moves import Move
from .view import Scope, View

#: Whether a replacement's holder refills from the pool in the place of the task it loses.
REFILL_REPLACE = True


def _exchanged(path: Sequence[int], give: int, take: int, at: int) -> tuple[int, ...]:
    """``path`` with ``take`` on edge ``at`` (or in ``give``'s place, ``at < 0``) and without ``give``."""
    new = list(path)
    if at < 0:
        new[new.index(give)] = take
    else:
        new.insert(at, take)
        new.remove(give)
    return tuple(new)


def _candidates(problem: Problem, i: int, known: View, scope: Scope) -> np.ndarray:
    """The tasks a replacement of agent ``i`` may take: not its own, ones it may do, in scope."""
    return np.flatnonzero((known.owner != i) & problem.eligible[i] & scope.tasks)


def replace(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best replacement: a task of the pool or of another agent for an own task,
    which returns to the pool (a full agent's trade)."""
    path = paths[i]
    cand = _candidates(problem, i, known, scope)
    if not path or not len(cand):
        return None
    own = scope.own if scope.own is not None else Own(problem, i, path, scope.raw)
    cost, edge = own.without(cand)
    extra = cost - own.saved()[:, None]  # (k, C): how much longer the path gets
    gain = problem.reward[cand][None, :] - problem.reward[list(path)][:, None] - problem.epd[i] * extra
    gain = gain - known.value[cand][None, :] + (known.refill[cand][None, :] if REFILL_REPLACE else 0.0)
    gain = np.where(fits(problem, i, float(known.length[i]), extra), gain, -np.inf)
    c, r = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[c, r] > margin:
        return None
    take, give = int(cand[r]), int(path[c])
    h, new = int(known.owner[take]), _exchanged(path, give, take, int(edge[c, r]))
    if h < 0:
        return Move("replace", i, (take, give), float(gain[c, r]), new)
    rest = [t for t in paths[h] if t != take]
    tasks: tuple[int, ...] = (take, give)
    if REFILL_REPLACE and known.refill[take] > 0:
        refill = int(known.refill_with[take])
        rest.insert(place(problem, h, rest, refill), refill)
        tasks += (refill,)
    return Move("replace", i, tasks, float(gain[c, r]), new, h, tuple(rest))


def _into_holders(
    problem: Problem, paths: Sequence[Sequence[int]], known: View, held: np.ndarray, own: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(H, k)``: the least extra distance for the holder of each ``held`` task to insert each of
    ``own`` into its path once that task is gone, and the edge of its path it takes there (``-1``:
    in the task's place): :func:`without` for every holder at once."""
    hh = known.owner[held]
    holders = np.flatnonzero(np.bincount(hh, minlength=problem.n_agents))
    routes = [stops(paths[int(h)]) for h in holders]
    sizes = np.array([len(r) - 1 for r in routes])  # edges per holder
    eh = np.repeat(holders, sizes)[:, None]
    eu = np.concatenate([r[:-1] for r in routes])[:, None]
    ev = np.concatenate([r[1:] for r in routes])[:, None]
    g = own[None, :]
    d = leg(problem, eh, eu, g) + leg(problem, eh, g, ev) - leg(problem, eh, eu, ev)  # (E, k)
    where = np.searchsorted(holders, hh)
    base, n_edges = (np.cumsum(sizes) - sizes)[where], sizes[where]
    cols = np.arange(len(own))[None, :]
    best, edge = np.full((len(held), len(own)), np.inf), np.full((len(held), len(own)), -1)
    if legs.ANYWHERE:
        rank = np.repeat(np.arange(len(holders)), sizes)[:, None]
        order = np.argsort(rank * (np.ptp(d) + 1.0) + (d - d.min()), axis=0, kind="stable")  # by holder, cost
        at = known.at[held][:, None] + 1  # the task's stop
        for r in range(3):
            rows = order[np.minimum(base + r, len(d) - 1)[:, None], cols]
            e = rows - base[:, None]
            free = (r < n_edges)[:, None] & (e != at - 1) & (e != at) & np.isinf(best)
            best = np.where(free, d[rows, cols], best)
            edge = np.where(free, e, edge)
    h, pj, nj = hh[:, None], known.prev[held][:, None], known.next[held][:, None]
    bridge = leg(problem, h, pj, g) + leg(problem, h, g, nj) - leg(problem, h, pj, nj)
    return np.minimum(best, bridge), np.where(bridge <= best, -1, edge)


def swap(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best swap: one own task for one of another agent's (SWAP*)."""
    path = paths[i]
    held = np.flatnonzero((known.owner >= 0) & (known.owner != i) & scope.tasks & problem.eligible[i])
    if not path or not len(held):
        return None
    tables = scope.own if scope.own is not None else Own(problem, i, path, scope.raw)
    tables.without(_candidates(problem, i, known, scope))  # a replacement's columns too, in one go
    own = np.asarray(path, dtype=np.int64)
    cost_i, edge_i = tables.without(held)
    d_i = cost_i - tables.saved()[:, None]  # (k, H): i gives its row's task, takes the column's
    hh, pj, nj = known.owner[held], known.prev[held], known.next[held]
    saved_h = leg(problem, hh, pj, held) + leg(problem, hh, held, nj) - leg(problem, hh, pj, nj)
    ok = fits(problem, i, float(known.length[i]), d_i) & problem.eligible[hh][:, own].T  # i's side fits
    # the holder's side costs at least -saved_h (an insertion costs >= 0): a bound on each column,
    # over the rows whose own side fits
    keep = np.max(np.where(ok, -problem.epd[i] * d_i, -np.inf), axis=0) + problem.epd[hh] * saved_h > margin
    if not keep.any():
        return None
    held, hh, saved_h, d_i, edge_i, ok = held[keep], hh[keep], saved_h[keep], d_i[:, keep], edge_i[:, keep], ok[:, keep]
    cost_h, edge_h = _into_holders(problem, paths, known, held, own)
    d_h = (cost_h - saved_h[:, None]).T  # (k, H): the holder gives the column's task, takes the row's
    ok &= problem.epd[hh] * (known.length[hh] + d_h) <= problem.energy[hh] * (1 + ENERGY_RTOL) + 1e-9
    gain = np.where(ok, -problem.epd[i] * d_i - problem.epd[hh] * d_h, -np.inf)
    g, c = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[g, c] > margin:
        return None
    give, take, h = int(own[g]), int(held[c]), int(hh[c])
    new = _exchanged(path, give, take, int(edge_i[g, c]))
    theirs = _exchanged(paths[h], take, give, int(edge_h[c, g]))
    return Move("swap", i, (take, give), float(gain[g, c]), new, h, theirs)
