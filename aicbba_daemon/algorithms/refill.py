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
from ..core.scoring import path_length
from .legs import fits, leg, stop_rows, stops


@dataclass
class Refill:
    """One holder's refill scores while its path is the same."""

    path: tuple[int, ...]
    pool: np.ndarray  # (M,) the pool tasks it may take, as last read
    scored: np.ndarray  # (M,) the columns of ``score`` computed
    score: np.ndarray  # (k, M) per task of the path, the gain of each scored pool task
    best: np.ndarray  # (k,) the best score over ``pool``
    task: np.ndarray  # (k,) its task (the lowest index among equal scores)


def _refill(problem: Problem, h: int, path: Sequence[int], cand: np.ndarray) -> np.ndarray:
    """``(k, C)``: for each task of ``h``'s path, the gain of inserting each of ``cand`` (pool
    tasks) once the task is gone; ``-inf`` where it does not fit. Each column on its own."""
    k = len(path)
    s, c = stops(path), cand[None, :]
    out, into = stop_rows(problem, h, s, cand)
    detour = out[:-1] + into[1:] - leg(problem, h, s[:-1], s[1:])[:, None]  # (k + 1, P)
    order = np.argsort(detour, axis=0, kind="stable")[:3]  # the three cheapest edges per task
    t = np.arange(1, k + 1)[:, None]  # the removed task's stop; it touches edges t - 1 and t
    best = np.full((k, len(cand)), np.inf)
    for r in range(min(3, k + 1)):
        e = order[r][None, :]
        free = (e != t - 1) & (e != t) & np.isinf(best)
        best = np.where(free, detour[order[r], np.arange(len(cand))][None, :], best)
    bridge = out[:-2] + into[2:] - leg(problem, h, s[:-2], s[2:])[:, None]
    best = np.minimum(best, bridge)
    cur = s[1:-1]
    saved = leg(problem, h, s[:-2], cur) + leg(problem, h, cur, s[2:]) - leg(problem, h, s[:-2], s[2:])
    length = path_length(problem, h, path) - saved
    ok = fits(problem, h, 0.0, length[:, None] + best)
    return np.where(ok, problem.reward[c] - problem.epd[h] * best, -np.inf)


def _first_best(score: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the best of ``score``'s columns and its task (``cols``: ascending; ties to the first)."""
    col = np.argmax(score, axis=1)
    return score[np.arange(len(score)), col], cols[col]


def _holder(problem: Problem, h: int, path: tuple[int, ...], pool: np.ndarray, last: Refill | None) -> Refill:
    """Holder ``h``'s :class:`Refill` for the ``pool`` it may take, from its ``last`` one if any."""
    if last is None or last.path != path:
        cand = np.flatnonzero(pool)
        part = _refill(problem, h, path, cand)
        score = np.full((len(path), problem.n_tasks), -np.inf)
        score[:, cand] = part
        return Refill(path, pool, pool.copy(), score, *_first_best(part, cand))
    added, removed = pool & ~last.pool, last.pool & ~pool
    if not added.any() and not removed.any():
        return last
    fresh = np.flatnonzero(added & ~last.scored)
    if len(fresh):
        last.score[:, fresh] = _refill(problem, h, path, fresh)
        last.scored[fresh] = True
    best, task = last.best.copy(), last.task.copy()
    redo = removed[task]  # rows whose best task left the pool
    if added.any():
        cols = np.flatnonzero(added)
        b, t = _first_best(last.score[:, cols], cols)
        up = ~redo & ((b > best) | ((b == best) & (t < task)))
        best[up], task[up] = b[up], t[up]
    if redo.any():
        cand = np.flatnonzero(pool)
        best[redo], task[redo] = _first_best(last.score[np.ix_(redo, cand)], cand)
    return Refill(path, pool, last.scored, last.score, best, task)


def refills(
    problem: Problem, paths: Sequence[Sequence[int]], owner: np.ndarray, memo: dict[int, Refill] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """For every held task, the best gain of its holder inserting one unassigned task into its path
    once the task is gone, and that task; 0 and -1 where none. ``memo``: each holder's last
    :class:`Refill`, kept and updated."""
    gain, task = np.zeros(problem.n_tasks), np.full(problem.n_tasks, -1, dtype=np.int64)
    free = owner < 0
    for h, path in enumerate(paths):
        pool = free & problem.eligible[h]
        if not len(path) or not pool.any():
            continue
        if memo is None:
            cand = np.flatnonzero(pool)
            top, best = _first_best(_refill(problem, h, path, cand), cand)
        else:
            memo[h] = state = _holder(problem, h, tuple(path), pool, memo.get(h))
            top, best = state.best, state.task
        win, cur = top > 0, np.asarray(path, dtype=np.int64)
        gain[cur[win]], task[cur[win]] = top[win], best[win]
    return gain, task
