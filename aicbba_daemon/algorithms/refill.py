"""The holders' refills of the improvement phase (``view.py``): for every held task, the best gain
of its holder inserting one unassigned task into its path once the task is gone (an ejection
chain's second link), and that task.

A task's column of a holder's scores is a function of the holder's path and the task alone
(:func:`_refill`), so a holder whose path is the same keeps its scores (:class:`Refill`) and, as
the pool changes, scores only the tasks new to it and re-reads only the rows whose best task
left the pool: the same best (ties to the lower task index) as scoring the whole pool again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_length
from .legs import END, START, leg


@dataclass
class Refill:
    """One holder's refill scores while its path is the same."""

    path: tuple[int, ...]
    pool: np.ndarray  # (M,) the pool tasks it may take, as last read
    scored: np.ndarray  # (M,) the columns of ``score`` computed
    score: np.ndarray  # (k, M) per task of the path, the gain of each scored pool task
    best: np.ndarray  # (k,) the best score over ``pool``
    task: np.ndarray  # (k,) its task (the lowest index among equal scores)
    wins: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the path tasks that gain, theirs

    def winners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path's tasks whose refill gains (best > 0), their gains and their refill tasks."""
        if self.wins is None:
            win = self.best > 0
            self.wins = (np.asarray(self.path, dtype=np.int64)[win], self.best[win], self.task[win])
        return self.wins


def _refill(problem: Problem, hs: Sequence[int], paths: Sequence[Sequence[int]], cand: np.ndarray) -> list[np.ndarray]:
    """Per holder ``h`` of ``hs``, ``(k, C)``: for each task of its path, the gain of inserting each
    of ``cand`` (pool tasks) once the task is gone; ``-inf`` where it does not fit. Each column on
    its own; every holder at once, its path padded to the longest (padding edges cost ``inf``)."""
    ks = np.array([len(paths[h]) for h in hs])
    k_max, hh = int(ks.max()), np.asarray(hs, dtype=np.int64)
    s = np.full((len(hs), k_max + 2), END, dtype=np.int64)
    s[:, 0] = START
    for r, h in enumerate(hs):
        s[r, 1 : ks[r] + 1] = paths[h]
    h3, c = hh[:, None, None], cand[None, None, :]
    u, v = s[:, :-1, None], s[:, 1:, None]
    detour = leg(problem, h3, u, c) + leg(problem, h3, c, v) - leg(problem, h3, u, v)  # (H, k + 1, C)
    detour = np.where(np.arange(k_max + 1)[None, :, None] > ks[:, None, None], np.inf, detour)
    order = np.argsort(detour, axis=1, kind="stable")[:, :3]  # the three cheapest edges per task
    t = np.arange(1, k_max + 1)[None, :, None]  # the removed task's stop; it touches edges t - 1 and t
    best = np.full((len(hs), k_max, len(cand)), np.inf)
    for r in range(min(3, k_max + 1)):
        e = order[:, r : r + 1, :]
        free = (e != t - 1) & (e != t) & np.isinf(best)
        best = np.where(free, np.take_along_axis(detour, e, axis=1), best)
    a, b = s[:, :-2, None], s[:, 2:, None]
    best = np.minimum(best, leg(problem, h3, a, c) + leg(problem, h3, c, b) - leg(problem, h3, a, b))
    h2, cur = hh[:, None], s[:, 1:-1]
    saved = leg(problem, h2, s[:, :-2], cur) + leg(problem, h2, cur, s[:, 2:]) - leg(problem, h2, s[:, :-2], s[:, 2:])
    length = np.array([path_length(problem, h, paths[h]) for h in hs])[:, None] - saved
    room = (problem.energy[hh] * (1 + ENERGY_RTOL) + 1e-9)[:, None, None]  # fits(), per holder
    ok = problem.epd[h3] * (0.0 + (length[:, :, None] + best)) <= room
    out = np.where(ok, problem.reward[c] - problem.epd[h3] * best, -np.inf)
    return [out[r, : ks[r]] for r in range(len(hs))]


def _first_best(score: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the best of ``score``'s columns and its task (``cols``: ascending; ties to the first)."""
    col = np.argmax(score, axis=1)
    return score[np.arange(len(score)), col], cols[col]


def _update(state: Refill, pool: np.ndarray) -> Refill:
    """``state`` (its path the same, its new pool tasks scored) for the pool it may take now."""
    added, removed = pool & ~state.pool, state.pool & ~pool
    best, task = state.best.copy(), state.task.copy()
    redo = removed[task]  # rows whose best task left the pool
    if added.any():
        cols = np.flatnonzero(added)
        b, t = _first_best(state.score[:, cols], cols)
        up = ~redo & ((b > best) | ((b == best) & (t < task)))
        best[up], task[up] = b[up], t[up]
    if redo.any():
        cand = np.flatnonzero(pool)
        best[redo], task[redo] = _first_best(state.score[np.ix_(redo, cand)], cand)
    return Refill(state.path, pool, state.scored, state.score, best, task)


def refills(
    problem: Problem, paths: Sequence[Sequence[int]], owner: np.ndarray, memo: dict[int, Refill] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """For every held task, the best gain of its holder inserting one unassigned task into its path
    once the task is gone, and that task; 0 and -1 where none. ``memo``: each holder's last
    :class:`Refill`, kept and updated (a holder whose path is the same scores only the pool tasks
    new to it); the holders to score are scored at once."""
    gain, task = np.zeros(problem.n_tasks), np.full(problem.n_tasks, -1, dtype=np.int64)
    free = owner < 0
    rows = [(h, tuple(p), free & problem.eligible[h]) for h, p in enumerate(paths) if len(p)]
    rows = [(h, path, pool) for h, path, pool in rows if pool.any()]
    memo = {} if memo is None else memo
    new = [h for h, path, _ in rows if h not in memo or memo[h].path != path]
    if new:  # every pool task any of them may take, for each
        cols = np.flatnonzero(free & problem.eligible[new].any(axis=0))
        for h, part in zip(new, _refill(problem, new, paths, cols)):
            score = np.full((len(paths[h]), problem.n_tasks), -np.inf)
            score[:, cols] = part
            scored = np.zeros(problem.n_tasks, dtype=bool)
            scored[cols] = True
            cand = np.flatnonzero(free & problem.eligible[h])
            memo[h] = Refill(
                tuple(paths[h]), free & problem.eligible[h], scored, score, *_first_best(score[:, cand], cand)
            )
    old = [(h, pool) for h, _, pool in rows if h not in new]
    fresh = [(h, pool & ~memo[h].scored) for h, pool in old]
    fresh = [(h, f) for h, f in fresh if f.any()]
    if fresh:  # the pool tasks new to any of them, for each
        cols = np.flatnonzero(np.logical_or.reduce([f for _, f in fresh]))
        for (h, _), part in zip(fresh, _refill(problem, [h for h, _ in fresh], paths, cols)):
            memo[h].score[:, cols] = part
            memo[h].scored[cols] = True
    for h, pool in old:
        if not np.array_equal(pool, memo[h].pool):
            memo[h] = _update(memo[h], pool)
    for h, _, _ in rows:
        cur, top, best = memo[h].winners()
        gain[cur], task[cur] = top, best
    return gain, task
