"""CBBA phase I: bundle building by best insertion, vectorised with numpy.

:class:`Planner` keeps, for one agent's current path, the detour rows ``detour[n, j]``: the extra
distance of inserting task j between the path's (n-1)-th and n-th stop (row 0 follows the start,
the last row leads to the end, or nowhere for an open path), and each task's least detour
``best_d`` over the rows. Inserting task j into leg n replaces row n by two new rows; a task's
least detour then only changes where a new row is lower (one ``minimum``), or where the replaced
row was its only minimum and both new rows are higher: only those tasks are rescored over every
row. Growing a bundle of k tasks thus costs O(M) per insertion instead of a min over the whole
(k+1, M) matrix, and both survive from round to round while the path is unchanged. Rows live
in slots (``_order`` maps path position to slot), so an insertion moves no row.

Bids are warped (Choi, Brunet, How 2009, Lemma 4; the paper's eq. 4): the bid placed on a task is
``min(raw score, previous bid in the bundle)``, so bids never increase along a bundle and CBBA
stays conflict-free with non-DMG scores. The task chosen is the one with the highest raw score
among those the warped bid can win. Raw scores are checked for DMG as the bundle grows (a
candidate's score must not rise after another task is added); violations are counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .heuristics import bid_scores
from .model import Problem
from .scoring import path_length

NONE = -1
#: Relative tolerance when checking that raw scores did not increase (DMG).
DMG_RTOL = 1e-9
REPLAN_MARGIN = 0.2  # a live mission's held tasks change hands only for a bid this much higher (docs/live.md)


class Planner:
    """Best-insertion costs for agent ``i``'s path; the path is owned and mutated here.

    ``best_d`` is exact for the open tasks (biddable, not in the path); for the others it is
    some finite detour, only ever read through the feasibility mask.
    """

    def __init__(self, problem: Problem, i: int, allowed: np.ndarray | None = None, fixed: int = 0) -> None:
        self.p = problem
        self.i = i
        self.fixed = fixed  # the path's first ``fixed`` stops stay first: nothing is inserted before them
        self.biddable = problem.eligible[i] if allowed is None else problem.eligible[i] & allowed
        m = problem.n_tasks
        self.cap = int(problem.capacity[i])
        self._epd, self._energy = float(problem.epd[i]), float(problem.energy[i])
        self._budgeted = bool(np.isfinite(self._energy))
        self._dtt, self._dst = problem.dist_tt, problem.dist_st[i]
        self._dte = problem.dist_te[i] if problem.has_end[i] else None
        self._rows = np.empty((min(self.cap, 8) + 3, m))  # detour rows by slot, grown on demand
        self._order = np.zeros(self._rows.shape[0], dtype=np.intp)  # [:len(path)+1]: slot of each row
        self._free = list(range(self._rows.shape[0] - 1, 0, -1))
        self.path: list[int] = []
        self.length = float(problem.dist_se[i])
        self.in_path = np.zeros(m, dtype=bool)
        self.open = self.biddable.copy()  # biddable and not yet in the path
        self._rows[0] = self._row(0)
        self.best_d = self._rows[0].copy()

    # -- detour rows -------------------------------------------------------------------------
    def _row(self, n: int) -> np.ndarray:
        """Detour row n of the current path (a new array): from stop n-1 via each task to stop n,
        less the direct leg; stop -1 is the start, stop len(path) the end (nowhere if open)."""
        path = self.path
        if n == 0:
            from_prev, prev = self._dst, None
        else:
            prev = path[n - 1]
            from_prev = self._dtt[prev]
        if n < len(path):
            nxt = path[n]
            row = from_prev + self._dtt[nxt]
            row -= float(self._dst[nxt] if prev is None else self._dtt[prev, nxt])
        elif self._dte is not None:
            row = from_prev + self._dte
            row -= float(self.p.dist_se[self.i] if prev is None else self._dte[prev])
        else:  # an open path's last leg leads nowhere
            row = from_prev.copy()
        return row

    def _reserve(self, rows: int) -> None:
        have = self._rows.shape[0]
        if rows > have:
            grown = np.empty((max(rows, 2 * have), self._rows.shape[1]))
            grown[:have] = self._rows
            self._free.extend(range(grown.shape[0] - 1, have - 1, -1))
            self._rows = grown
            order = np.zeros(grown.shape[0], dtype=np.intp)
            order[:have] = self._order
            self._order = order

    @property
    def detour(self) -> np.ndarray:
        """The (len(path)+1, M) detour matrix of the current path (a copy, rows in path order)."""
        return self._rows[self._order[: len(self.path) + 1]]

    # -- path edits --------------------------------------------------------------------------
    def set_path(self, path: list[int]) -> None:
        """Replace the path (recomputes every row and best detour; a no-op when unchanged)."""
        if path == self.path:
            return
        self.path = list(path)
        k = len(self.path)
        self._reserve(k + 3)
        self._order[: k + 1] = np.arange(k + 1)
        self._free = list(range(self._rows.shape[0] - 1, k, -1))
        self.in_path[:] = False
        self.in_path[self.path] = True
        np.greater(self.biddable, self.in_path, out=self.open)
        rows = self._rows
        for n in range(k + 1):
            rows[n] = self._row(n)
        self.best_d = rows[min(self.fixed, k) : k + 1].min(axis=0)
        self.length = path_length(self.p, self.i, self.path)

    def insert(self, j: int, pos: int) -> None:
        """Insert task j before stop ``pos``: two new rows, then rescore only the tasks they touch."""
        k = len(self.path)
        if k + 3 > self._rows.shape[0]:
            self._reserve(k + 3)
        rows, order, free = self._rows, self._order, self._free
        old = int(order[pos])
        self.length += float(rows[old, j])
        self.path.insert(pos, j)
        self.in_path[j] = True
        self.open[j] = False
        r0, r1 = self._row(pos), self._row(pos + 1)
        low = np.minimum(r0, r1)
        d = self.best_d
        stale = ((rows[old] == d) & (low > d) & self.open).nonzero()[0]  # lost their only best row
        order[pos + 2 : k + 2] = order[pos + 1 : k + 1]
        order[pos] = s0 = free.pop()
        order[pos + 1] = s1 = free.pop()
        free.append(old)
        rows[s0], rows[s1] = r0, r1
        np.minimum(d, low, out=d)
        if stale.size:
            d[stale] = rows[order[min(self.fixed, k + 1) : k + 2, None], stale].min(axis=0)

    # -- queries -----------------------------------------------------------------------------
    @property
    def energy_left(self) -> float:
        return self._energy - self._epd * self.length

    def best_insertions(self) -> tuple[np.ndarray, np.ndarray]:
        """Least extra energy of every task over all insertion positions, and which are feasible.

        The energies are exact where feasible; elsewhere they are finite but may be stale. The
        array may be the planner's own: read it, do not write it.
        """
        epd = self._epd
        d_energy = self.best_d * epd if epd != 1.0 else self.best_d
        if len(self.path) >= self.cap:
            return d_energy, np.zeros_like(self.open)
        if self._budgeted:
            return d_energy, self.open & (d_energy <= self._energy - epd * self.length)
        return d_energy, self.open

    def best_position(self, j: int) -> int:
        """Where inserting task j costs least (the first such position on ties), after the fixed stops."""
        first = min(self.fixed, len(self.path))
        return first + int(self._rows[self._order[first : len(self.path) + 1], j].argmin())

    def raw_scores(self, heuristic: str) -> np.ndarray:
        """Raw heuristic scores of every task, 0 where the insertion is infeasible."""
        d_energy, feasible = self.best_insertions()
        c = bid_scores(heuristic, self.p.reward, d_energy, self.energy_left)
        c *= feasible
        return c


@dataclass
class BuildStats:
    """What one bundle build observed: DMG violations among raw scores, warps applied."""

    dmg_violations: int = 0
    warped: int = 0


def build_bundle(
    planner: Planner,
    heuristic: str,
    y: np.ndarray,
    z: np.ndarray,
    bundle: list[int],
    bids: list[float],
    guard: np.ndarray | None = None,
) -> BuildStats:
    """Grow ``bundle`` (and the planner's path) greedily while a task can be won; mutates y, z, bids.

    Agent i outbids the holder of task j when its warped bid is higher, or equal and i has the
    lower index (no holder ranks last); ``guard``: see :func:`guarded`.
    """
    i = planner.i
    stats = BuildStats()
    threshold = guarded(win_threshold(i, y, z, planner.p.n_agents), i, z, guard)
    tol = DMG_RTOL * max(1.0, float(planner.p.reward.max(initial=0.0)))
    prev_c: np.ndarray | None = None
    while len(planner.path) < planner.cap:
        c = planner.raw_scores(heuristic)
        if prev_c is not None:
            stats.dmg_violations += int(np.count_nonzero(c > prev_c + tol))
        warped = np.minimum(c, bids[-1]) if bids else c
        candidates = np.where(warped > threshold, c, -np.inf)
        j = int(candidates.argmax())
        if candidates[j] == -np.inf:  # nothing winnable
            break
        bid = float(warped[j])
        stats.warped += int(bid < c[j])
        planner.insert(j, planner.best_position(j))
        bundle.append(j)
        bids.append(bid)
        y[j], z[j], threshold[j] = bid, i, np.inf
        prev_c = c
        prev_c[j] = 0.0
    return stats


def greedy_cut(
    planner: Planner,
    heuristic: str,
    y: np.ndarray,
    z: np.ndarray,
    bundle: list[int],
    threshold: np.ndarray | None = None,
    kept: int = 0,
    margin: float | None = None,
    freed: np.ndarray | None = None,
) -> int:
    """The first bundle position where, with what the agent knows now, greedy would pick another task.

    ``planner`` must hold the path before the bundle (the base path). The bundle is replayed in
    the order it was built; at each position the raw score of the task taken is compared with the
    best raw score of any task the agent could win now. A task freed after the agent moved on
    (its holder was outbid elsewhere) shows up as such a rival. Used for DMG heuristics, whose
    bids are not warped, so the replay's scores are the bids the agent would place. ``threshold``:
    :func:`win_threshold` with the bundle's tasks at inf (computed when not given). The first
    ``kept`` positions (kept by a live mission's replan policy, ``AgentState.kept``) are not
    auctioned again: they yield to no rival (``margin``: only to one better by that much), except
    to a better task of ``freed`` (``AgentState.freed``: a departed robot was executing it, and the
    others freed it after the takeover delay): it is auctioned against the kept ones too.
    """
    if threshold is None:
        threshold = win_threshold(planner.i, y, z, planner.p.n_agents)
        threshold[bundle] = np.inf  # the bundle's own tasks are not rivals
    for n, j in enumerate(bundle):
        c = planner.raw_scores(heuristic)
        winnable = c > threshold
        rival = np.where(winnable, c, -np.inf).max(initial=-np.inf)
        if n >= kept:
            if rival > c[j]:
                return n  # greedy would pick the rival here: release from n
        elif margin is not None and rival > c[j] * (1.0 + margin):
            return n  # a kept task yields to a rival better by the margin asked for
        elif freed is not None and np.where(winnable & freed, c, -np.inf).max(initial=-np.inf) > c[j]:
            return n  # a kept task yields to a better task a departure freed
        planner.insert(j, planner.best_position(j))
    return len(bundle)


def guarded(threshold: np.ndarray, i: int, z: np.ndarray, guard: np.ndarray | None) -> np.ndarray:
    """``threshold`` raised by :data:`REPLAN_MARGIN` on the ``guard`` tasks another agent holds:
    in a live mission, the tasks held when it began (``AgentState.guard``) change hands only for
    a bid that much higher, so a new task does not set off a cascade of small gains."""
    if guard is not None:
        held = guard & (z != NONE) & (z != i)
        threshold[held] *= 1.0 + REPLAN_MARGIN
    return threshold


def win_threshold(i: int, y: np.ndarray, z: np.ndarray, n_agents: int) -> np.ndarray:
    """A bid b wins task j iff ``b > threshold[j]``.

    Where agent i ranks before the holder (a lower index, or no holder) an equal bid wins, so the
    test is b >= y_j and b > 0; elsewhere it is b > y_j (bids are never negative).
    """
    ranks_before = i < _holder_rank(z, n_agents)
    return np.where(ranks_before, np.maximum(np.nextafter(y, -np.inf), 0.0), y)


def _holder_rank(z: np.ndarray, n_agents: int) -> np.ndarray:
    """Tie-break rank of each task's current holder: its index, or n_agents for none."""
    return np.where(z == NONE, n_agents, z)
