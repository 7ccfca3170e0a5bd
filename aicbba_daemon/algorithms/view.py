"""What every agent derives from the agreed paths before it bids in the improvement phase.

A route's stops are task indices, :data:`START` and :data:`END`; :func:`leg` gives their
distances for any agent (``END`` is zero distance from every task of an open path). The
:class:`View` of a round (:func:`view`) holds each task's owner and **holding value** (how much
its holder's path score drops without it), the holders' refills from the pool, the path lengths,
and the tables of blocks (:class:`Segments`) and cut points (:class:`Cuts`) that the bids of
``moves.py`` evaluate at once; :func:`nearest` gives one bidder's granular neighbourhood.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_length

START, END = -1, -2
#: Longest block a segment relocation moves.
SEGMENT_MAX = 4


_MATRICES: OrderedDict[int, tuple[Problem, np.ndarray]] = OrderedDict()


def _stop_matrix(problem: Problem) -> np.ndarray:
    """Distances between all stops of all agents, ``(M + 2N)^2``: tasks ``0..M-1``, agent ``i``'s
    start ``M + i`` and end ``M + N + i`` (rows and columns that no route uses are 0)."""
    key = id(problem)
    if key in _MATRICES and _MATRICES[key][0] is problem:
        _MATRICES.move_to_end(key)
        return _MATRICES[key][1]
    m, n = problem.n_tasks, problem.n_agents
    out = np.zeros((m + 2 * n, m + 2 * n))
    out[:m, :m] = problem.dist_tt
    out[m : m + n, :m] = problem.dist_st
    out[:m, m + n :] = problem.dist_te.T
    out[np.arange(m, m + n), np.arange(m + n, m + 2 * n)] = problem.dist_se
    _MATRICES[key] = (problem, out)
    while len(_MATRICES) > 4:
        _MATRICES.popitem(last=False)
    return out


def leg(problem: Problem, i: np.ndarray | int, x: np.ndarray | int, y: np.ndarray | int) -> np.ndarray:
    """Distances from stops ``x`` to stops ``y`` of agent(s) ``i`` (all broadcast together)."""
    m, n = problem.n_tasks, problem.n_agents
    x, y = np.asarray(x, dtype=np.int64), np.asarray(y, dtype=np.int64)
    cx = np.where(x >= 0, x, np.where(x == START, m + i, m + n + i))
    cy = np.where(y >= 0, y, np.where(y == START, m + i, m + n + i))
    return _stop_matrix(problem)[cx, cy]


def stops(path: Sequence[int]) -> np.ndarray:
    """``[START, *path, END]``."""
    return np.concatenate([[START], np.asarray(path, dtype=np.int64), [END]]).astype(np.int64)


def owners(problem: Problem, paths: Sequence[Sequence[int]]) -> np.ndarray:
    """``owner[j]``: the agent whose path holds task ``j``, or -1."""
    owner = np.full(problem.n_tasks, -1, dtype=np.int64)
    for i, path in enumerate(paths):
        owner[list(path)] = i
    return owner


def holding_values(problem: Problem, paths: Sequence[Sequence[int]]) -> np.ndarray:
    """``value[j]``: how much task ``j``'s holder's path score drops without it (0 if unassigned)."""
    value = np.zeros(problem.n_tasks)
    for i, path in enumerate(paths):
        if path:
            s = stops(path)
            prev, cur, nxt = s[:-2], s[1:-1], s[2:]
            saved = leg(problem, i, prev, cur) + leg(problem, i, cur, nxt) - leg(problem, i, prev, nxt)
            value[cur] = problem.reward[cur] - problem.epd[i] * saved
    return value


def fits(problem: Problem, i: int, length: float, extra: np.ndarray) -> np.ndarray:
    """Whether agent ``i``'s path of ``length`` still fits its budget ``extra`` longer."""
    return problem.epd[i] * (length + extra) <= problem.energy[i] * (1 + ENERGY_RTOL) + 1e-9


def insertion(problem: Problem, i: int, path: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """For every task, agent ``i``'s least extra distance to insert it into ``path`` and where
    (the index it would take); ``inf`` where it may not (capability, capacity, budget, held)."""
    s = stops(path)
    tasks = np.arange(problem.n_tasks)
    u, v = s[:-1, None], s[1:, None]
    detour = leg(problem, i, u, tasks[None, :]) + leg(problem, i, tasks[None, :], v) - leg(problem, i, u, v)
    pos = np.argmin(detour, axis=0)
    best = detour[pos, tasks]
    ok = problem.eligible[i] & (len(path) < problem.capacity[i]) & fits(problem, i, path_length(problem, i, path), best)
    ok[list(path)] = False
    return np.where(ok, best, np.inf), pos


@dataclass(frozen=True)
class Segments:
    """Every block of 1 to :data:`SEGMENT_MAX` consecutive tasks of every path, with what its
    holder saves (in energy) without it. Computed once a round, shared by every bidder."""

    holder: np.ndarray
    at: np.ndarray  # index of the block's first task in its holder's path
    size: np.ndarray
    first: np.ndarray
    last: np.ndarray
    inner: np.ndarray  # distance along the block
    saved: np.ndarray  # epd_h * (distance the holder's route is shorter without the block)
    blocked: np.ndarray  # (S, N): the block holds a task agent i cannot do


def segments(problem: Problem, paths: Sequence[Sequence[int]]) -> Segments:
    """The :class:`Segments` of ``paths``."""
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("holder", "at", "size", "first", "last", "inner", "saved")}
    bad: list[np.ndarray] = []
    for h, path in enumerate(paths):
        s, k = stops(path), len(path)
        if not k:
            continue
        p = s[1:-1]
        step = np.concatenate([[0.0], np.cumsum(problem.dist_tt[p[:-1], p[1:]])])
        unable = np.hstack([np.zeros((problem.n_agents, 1)), np.cumsum(~problem.eligible[:, p], axis=1)])
        for size in range(1, min(SEGMENT_MAX, k) + 1):
            a = np.arange(k - size + 1)  # path index of the block's first task
            first, last, prev, nxt = p[a], p[a + size - 1], s[a], s[a + size + 1]
            inner = step[a + size - 1] - step[a]
            saved = leg(problem, h, prev, first) + inner + leg(problem, h, last, nxt) - leg(problem, h, prev, nxt)
            row = (np.full(len(a), h), a, np.full(len(a), size), first, last, inner, problem.epd[h] * saved)
            for key, val in zip(cols, row):
                cols[key].append(np.asarray(val))
            bad.append((unable[:, a + size] - unable[:, a] > 0).T)
    if not bad:
        none = np.zeros(0, dtype=np.int64)
        return Segments(none, none, none, none, none, np.zeros(0), np.zeros(0), np.zeros((0, problem.n_agents), bool))
    arr = {k: np.concatenate(v) for k, v in cols.items()}
    return Segments(**arr, blocked=np.vstack(bad))


def rows_of(table: Any, keep: np.ndarray) -> Any:
    """The rows ``keep`` of a table dataclass of arrays (:class:`Segments`, :class:`Cuts`)."""
    return type(table)(*(getattr(table, f.name)[keep] for f in fields(table)))


@dataclass(frozen=True)
class Scope:
    """What one bidder's bids consider: the tasks (a mask over tasks) and the partner agents."""

    tasks: np.ndarray
    agents: np.ndarray


def nearest(problem: Problem, i: int, path: Sequence[int], count: int) -> np.ndarray:
    """The ``count`` tasks nearest to agent ``i``'s route (least insertion detour), as a mask: the
    only ones its bids take from others or the pool (a granular neighbourhood, as in PyVRP's local
    search)."""
    if problem.n_tasks <= count:
        return np.ones(problem.n_tasks, dtype=bool)
    s = stops(path)
    tasks = np.arange(problem.n_tasks)[None, :]
    u, v = s[:-1, None], s[1:, None]
    detour = (leg(problem, i, u, tasks) + leg(problem, i, tasks, v) - leg(problem, i, u, v)).min(axis=0)
    near = np.zeros(problem.n_tasks, dtype=bool)
    near[np.argpartition(detour, count)[:count]] = True
    return near


@dataclass(frozen=True)
class View:
    """What every agent derives from the agreed paths before bidding (the same everywhere)."""

    owner: np.ndarray  # (M,) holder or -1
    value: np.ndarray  # (M,) holding values
    prev: np.ndarray  # (M,) the stop before each held task in its holder's path
    next: np.ndarray  # (M,) the stop after it
    length: np.ndarray  # (N,) path lengths
    seg: Segments
    cut: Cuts
    refill: np.ndarray  # (M,) what the holder of a task gains by inserting a pool task in its place
    refill_with: np.ndarray  # (M,) that pool task (-1: none gains)


def refills(problem: Problem, paths: Sequence[Sequence[int]], owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every held task, the best gain of its holder inserting one unassigned task into its path
    once the task is gone (an ejection chain's second link), and that task; 0 and -1 where none."""
    gain, task = np.zeros(problem.n_tasks), np.full(problem.n_tasks, -1, dtype=np.int64)
    pool = np.flatnonzero(owner < 0)
    if not len(pool):
        return gain, task
    for h, path in enumerate(paths):
        k = len(path)
        cand = pool[problem.eligible[h, pool]]
        if not k or not len(cand):
            continue
        s, c = stops(path), cand[None, :]
        u, v = s[:-1, None], s[1:, None]
        detour = leg(problem, h, u, c) + leg(problem, h, c, v) - leg(problem, h, u, v)  # (k + 1, P)
        order = np.argsort(detour, axis=0, kind="stable")[:3]  # the three cheapest edges per task
        t = np.arange(1, k + 1)[:, None]  # the removed task's stop; it touches edges t - 1 and t
        best = np.full((k, len(cand)), np.inf)
        for r in range(min(3, k + 1)):
            e = order[r][None, :]
            free = (e != t - 1) & (e != t) & np.isinf(best)
            best = np.where(free, detour[order[r], np.arange(len(cand))][None, :], best)
        prev, nxt = s[:-2][:, None], s[2:][:, None]
        bridge = leg(problem, h, prev, c) + leg(problem, h, c, nxt) - leg(problem, h, prev, nxt)
        best = np.minimum(best, bridge)
        cur = s[1:-1]
        saved = leg(problem, h, s[:-2], cur) + leg(problem, h, cur, s[2:]) - leg(problem, h, s[:-2], s[2:])
        length = path_length(problem, h, path) - saved
        ok = fits(problem, h, 0.0, length[:, None] + best)
        score = np.where(ok, problem.reward[c] - problem.epd[h] * best, -np.inf)
        col = np.argmax(score, axis=1)
        top = score[np.arange(k), col]
        win = top > 0
        gain[cur[win]], task[cur[win]] = top[win], cand[col[win]]
    return gain, task


def view(problem: Problem, paths: Sequence[Sequence[int]]) -> View:
    """The :class:`View` of ``paths``."""
    prev = np.full(problem.n_tasks, START, dtype=np.int64)
    nxt = np.full(problem.n_tasks, END, dtype=np.int64)
    for path in paths:
        if path:
            s = stops(path)
            prev[s[1:-1]], nxt[s[1:-1]] = s[:-2], s[2:]
    length = np.array([path_length(problem, i, p) for i, p in enumerate(paths)])
    owner = owners(problem, paths)
    refill, refill_with = refills(problem, paths, owner)
    value = holding_values(problem, paths)
    return View(owner, value, prev, nxt, length, segments(problem, paths), cuts(problem, paths), refill, refill_with)


@dataclass(frozen=True)
class Cuts:
    """Every place a path may be cut (before its task ``b``, ``0..k``), for tail exchanges: the
    prefix's last stop and length, the tail's first stop and inner length, the path's last task."""

    holder: np.ndarray
    b: np.ndarray
    k: np.ndarray
    before: np.ndarray  # last stop of the prefix (START when b = 0)
    head: np.ndarray  # first stop of the tail (END when b = k)
    pre: np.ndarray  # distance START -> ... -> before
    suf: np.ndarray  # distance head -> ... -> the path's last task
    last: np.ndarray  # the path's last task (END for an empty path)
    unable: np.ndarray  # (C, N): tasks of the tail agent n cannot do


def cuts(problem: Problem, paths: Sequence[Sequence[int]]) -> Cuts:
    """The :class:`Cuts` of ``paths``."""
    rows: list[tuple[np.ndarray, ...]] = []
    for h, path in enumerate(paths):
        s, k = stops(path), len(path)
        legs = leg(problem, h, s[:-2], s[1:-1]) if k else np.zeros(0)
        pre = np.concatenate([[0.0], np.cumsum(legs)])
        inner = np.concatenate([np.cumsum(problem.dist_tt[s[2:-1], s[1:-2]][::-1])[::-1], [0.0, 0.0]]) if k else [0.0]
        bad = np.cumsum(~problem.eligible[:, s[1:-1]][:, ::-1], axis=1)[:, ::-1]
        unable = np.hstack([bad, np.zeros((problem.n_agents, 1))]).T
        b = np.arange(k + 1)
        rows.append(
            (
                np.full(k + 1, h),
                b,
                np.full(k + 1, k),
                s[b],
                s[b + 1],
                pre,
                np.asarray(inner)[: k + 1],
                np.full(k + 1, s[-2] if k else END),
                unable,
            )
        )
    cols = [np.concatenate([r[c] for r in rows]) for c in range(9)]
    return Cuts(cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6], cols[7], cols[8])
