"""CBBA phase I: bundle building by best insertion, vectorised with numpy.

:class:`Planner` keeps, for one agent's current path, the detour matrix ``detour[n, j]``: the extra
distance of inserting task j between the path's (n-1)-th and n-th stop (row 0 follows the start,
the last row leads to the end, or nowhere for an open path). Inserting a task changes two rows
only, so growing a bundle costs O(M) per insertion plus one min over the matrix, and the matrix
survives from round to round while the path is unchanged.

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


class Planner:
    """Best-insertion costs for agent ``i``'s path; the path is owned and mutated here."""

    def __init__(self, problem: Problem, i: int, allowed: np.ndarray | None = None) -> None:
        self.p = problem
        self.i = i
        self.biddable = problem.eligible[i] if allowed is None else problem.eligible[i] & allowed
        m = problem.n_tasks
        self.cap = int(problem.capacity[i])
        self._rows = np.empty((min(self.cap, 8) + 1, m))  # grown on demand
        self.path: list[int] = []
        self.length = float(problem.dist_se[i])
        self.in_path = np.zeros(m, dtype=bool)
        self.open = self.biddable.copy()  # biddable and not yet in the path
        self._no_end = np.zeros(m)  # an open path's last leg leads nowhere
        self._set_row(0)

    # -- detour rows -------------------------------------------------------------------------
    def _to_next(self, n: int) -> tuple[np.ndarray, float]:
        """Distances from every task to stop n, and from stop n-1 to stop n (n = len(path): end)."""
        p, i, path = self.p, self.i, self.path
        if n < len(path):
            nxt = path[n]
            prev_d = p.dist_st[i, nxt] if n == 0 else p.dist_tt[path[n - 1], nxt]
            return p.dist_tt[nxt], float(prev_d)
        if not p.has_end[i]:
            return self._no_end, 0.0
        prev_d = p.dist_se[i] if n == 0 else p.dist_te[i, path[n - 1]]
        return p.dist_te[i], float(prev_d)

    def _set_row(self, n: int) -> None:
        p, i, path = self.p, self.i, self.path
        from_prev = p.dist_st[i] if n == 0 else p.dist_tt[path[n - 1]]
        to_next, base = self._to_next(n)
        np.add(from_prev, to_next, out=self._rows[n])
        self._rows[n] -= base

    def _reserve(self, rows: int) -> None:
        if rows > self._rows.shape[0]:
            grown = np.empty((max(rows, 2 * self._rows.shape[0]), self._rows.shape[1]))
            grown[: self._rows.shape[0]] = self._rows
            self._rows = grown

    @property
    def detour(self) -> np.ndarray:
        """The (len(path)+1, M) detour matrix of the current path."""
        return self._rows[: len(self.path) + 1]

    # -- path edits --------------------------------------------------------------------------
    def set_path(self, path: list[int]) -> None:
        """Replace the path (recomputes every row; a no-op when unchanged)."""
        if path == self.path:
            return
        self.path = list(path)
        self._reserve(len(self.path) + 1)
        self.in_path[:] = False
        self.in_path[self.path] = True
        np.greater(self.biddable, self.in_path, out=self.open)
        for n in range(len(self.path) + 1):
            self._set_row(n)
        self.length = path_length(self.p, self.i, self.path)

    def insert(self, j: int, pos: int) -> None:
        """Insert task j before stop ``pos``; updates the two affected rows in O(M)."""
        k = len(self.path)
        self._reserve(k + 2)
        self.length += float(self._rows[pos, j])
        self._rows[pos + 2 : k + 2] = self._rows[pos + 1 : k + 1]
        self.path.insert(pos, j)
        self.in_path[j] = True
        self.open[j] = False
        self._set_row(pos)
        self._set_row(pos + 1)

    # -- queries -----------------------------------------------------------------------------
    @property
    def energy_left(self) -> float:
        return float(self.p.energy[self.i] - self.p.epd[self.i] * self.length)

    def best_insertions(self) -> tuple[np.ndarray, np.ndarray]:
        """Least extra energy of every task over all insertion positions, and which are feasible."""
        d_energy = self.detour.min(axis=0)
        epd = self.p.epd[self.i]
        if epd != 1.0:
            d_energy *= epd
        if len(self.path) >= self.cap:
            return d_energy, np.zeros_like(self.open)
        budget = self.p.energy[self.i]
        if np.isfinite(budget):
            return d_energy, self.open & (d_energy <= budget - epd * self.length)
        return d_energy, self.open

    def best_position(self, j: int) -> int:
        """Where inserting task j costs least (the first such position on ties)."""
        return int(self.detour[:, j].argmin())

    def raw_scores(self, heuristic: str) -> np.ndarray:
        """Raw heuristic scores of every task, 0 where the insertion is infeasible."""
        d_energy, feasible = self.best_insertions()
        c = bid_scores(heuristic, self.p.reward, d_energy, self.energy_left)
        return np.multiply(c, feasible, out=c)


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
) -> BuildStats:
    """Grow ``bundle`` (and the planner's path) greedily while a task can be won; mutates y, z, bids.

    Agent i outbids the holder of task j when its warped bid is higher, or equal and i has the
    lower index (no holder ranks last).
    """
    i = planner.i
    stats = BuildStats()
    threshold = _win_threshold(i, y, z, planner.p.n_agents)
    tol = DMG_RTOL * max(1.0, float(planner.p.reward.max(initial=0.0)))
    prev_c: np.ndarray | None = None
    while len(planner.path) < planner.cap:
        c = planner.raw_scores(heuristic)
        if prev_c is not None:
            stats.dmg_violations += int(np.count_nonzero(c > prev_c + tol))
        warped = np.minimum(c, bids[-1]) if bids else c
        winnable = warped > threshold
        if not winnable.any():
            break
        j = int(np.argmax(np.where(winnable, c, -np.inf)))
        stats.warped += int(warped[j] < c[j])
        planner.insert(j, planner.best_position(j))
        bundle.append(j)
        bids.append(float(warped[j]))
        y[j], z[j], threshold[j] = warped[j], i, np.inf
        prev_c = c
        prev_c[j] = 0.0
    return stats


def greedy_cut(planner: Planner, heuristic: str, y: np.ndarray, z: np.ndarray, bundle: list[int]) -> int:
    """The first bundle position where, with what the agent knows now, greedy would pick another task.

    ``planner`` must hold the path before the bundle (the base path). The bundle is replayed in
    the order it was built; at each position the raw score of the task taken is compared with the
    best raw score of any task the agent could win now. A task freed after the agent moved on
    (its holder was outbid elsewhere) shows up as such a rival. Used for DMG heuristics, whose
    bids are not warped, so the replay's scores are the bids the agent would place.
    """
    threshold = _win_threshold(planner.i, y, z, planner.p.n_agents)
    threshold[bundle] = np.inf  # the bundle's own tasks are not rivals
    for n, j in enumerate(bundle):
        c = planner.raw_scores(heuristic)
        rival = np.where(c > threshold, c, -np.inf).max(initial=-np.inf)
        if rival > c[j]:
            return n
        planner.insert(j, planner.best_position(j))
    return len(bundle)


def _win_threshold(i: int, y: np.ndarray, z: np.ndarray, n_agents: int) -> np.ndarray:
    """A bid b wins task j iff ``b > threshold[j]``.

    Where agent i ranks before the holder (a lower index, or no holder) an equal bid wins, so the
    test is b >= y_j and b > 0; elsewhere it is b > y_j (bids are never negative).
    """
    ranks_before = i < _holder_rank(z, n_agents)
    return np.where(ranks_before, np.maximum(np.nextafter(y, -np.inf), 0.0), y)


def _holder_rank(z: np.ndarray, n_agents: int) -> np.ndarray:
    """Tie-break rank of each task's current holder: its index, or n_agents for none."""
    return np.where(z == NONE, n_agents, z)
