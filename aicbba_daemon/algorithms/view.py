"""What every agent derives from the agreed paths before it bids in the improvement phase.

The distances along routes are in ``legs.py``, the holders' refills from the pool in
``refill.py``. The :class:`View` of a round (:func:`view`) holds each task's owner and **holding value** (how much
its holder's path score drops without it), the holders' refills from the pool, the path lengths,
and the tables of blocks (:class:`Segments`) and cut points (:class:`Cuts`) that the bids of
``moves.py`` evaluate at once; :func:`nearest` gives one bidder's granular neighbourhood.

Everything but the refills is a function of one holder's path alone, and the refills of one
holder's path and the pool tasks it may take: a :class:`ViewMemo` keeps each holder's last part,
so a round recomputes only the parts of the paths (and pools) that changed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..core.model import Problem
from ..core.scoring import path_length
from .legs import END, START, Own, detours, leg, stops
from .refill import Refill, refills

#: Longest block a segment relocation moves.
SEGMENT_MAX = 4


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


def _segment_rows(problem: Problem, h: int, path: Sequence[int]) -> list[np.ndarray]:
    """Holder ``h``'s rows of :class:`Segments` (one array per field)."""
    s, k = stops(path), len(path)
    n = problem.n_agents
    if not k:
        none = np.zeros(0, dtype=np.int64)
        return [none, none, none, none, none, np.zeros(0), np.zeros(0), np.zeros((0, n), bool)]
    p = s[1:-1]
    step = np.concatenate([[0.0], np.cumsum(problem.dist_tt[p[:-1], p[1:]])])
    unable = np.hstack([np.zeros((n, 1)), np.cumsum(~problem.eligible[:, p], axis=1)])
    sizes = np.concatenate([np.full(k - size + 1, size) for size in range(1, min(SEGMENT_MAX, k) + 1)])
    a = np.concatenate([np.arange(k - size + 1) for size in range(1, min(SEGMENT_MAX, k) + 1)])
    first, last, prev, nxt = p[a], p[a + sizes - 1], s[a], s[a + sizes + 1]
    inner = step[a + sizes - 1] - step[a]
    saved = leg(problem, h, prev, first) + inner + leg(problem, h, last, nxt) - leg(problem, h, prev, nxt)
    blocked = (unable[:, a + sizes] - unable[:, a] > 0).T
    return [np.full(len(a), h), a, sizes, first, last, inner, problem.epd[h] * saved, blocked]


def _cut_rows(problem: Problem, h: int, path: Sequence[int]) -> list[np.ndarray]:
    """Holder ``h``'s rows of :class:`Cuts` (one array per field)."""
    s, k = stops(path), len(path)
    legs = leg(problem, h, s[:-2], s[1:-1]) if k else np.zeros(0)
    pre = np.concatenate([[0.0], np.cumsum(legs)])
    inner = np.concatenate([np.cumsum(problem.dist_tt[s[2:-1], s[1:-2]][::-1])[::-1], [0.0, 0.0]]) if k else [0.0]
    bad = np.cumsum(~problem.eligible[:, s[1:-1]][:, ::-1], axis=1)[:, ::-1]
    unable = np.hstack([bad, np.zeros((problem.n_agents, 1))]).T
    b = np.arange(k + 1)
    last = s[-2] if k else END
    return [
        np.full(k + 1, h),
        b,
        np.full(k + 1, k),
        s[b],
        s[b + 1],
        pre,
        np.asarray(inner)[: k + 1],
        np.full(k + 1, last),
        unable,
    ]


@dataclass(frozen=True)
class _Part:
    """What one holder's path alone gives the :class:`View`."""

    path: tuple[int, ...]
    length: float
    score: float  # path_score, from the same length
    prev: np.ndarray  # per path task: the stop before it
    next: np.ndarray
    value: np.ndarray  # per path task: its holding value
    seg: list[np.ndarray]
    cut: list[np.ndarray]


def _part(problem: Problem, h: int, path: tuple[int, ...]) -> _Part:
    s = stops(path)
    prev, cur, nxt = s[:-2], s[1:-1], s[2:]
    saved = leg(problem, h, prev, cur) + leg(problem, h, cur, nxt) - leg(problem, h, prev, nxt)
    value = problem.reward[cur] - problem.epd[h] * saved
    length = path_length(problem, h, path)
    score = float(problem.reward[list(path)].sum()) - float(problem.epd[h]) * length  # path_score's numbers
    segs, cut = _segment_rows(problem, h, path), _cut_rows(problem, h, path)
    return _Part(path, length, score, prev, nxt, value, segs, cut)


@dataclass
class ViewMemo:
    """Each holder's last :class:`_Part` and refills, so :func:`view` recomputes only what changed."""

    parts: dict[int, _Part] = field(default_factory=dict)
    refills: dict[int, Refill] = field(default_factory=dict)
    keep_refills: bool = True  # False: the refills are computed afresh each round (less memory)


def rows_of(table: Any, keep: np.ndarray) -> Any:
    """The rows ``keep`` of a table dataclass of arrays (:class:`Segments`, :class:`Cuts`)."""
    return type(table)(*(getattr(table, f.name)[keep] for f in fields(table)))


@dataclass(frozen=True)
class Scope:
    """What one bidder's bids consider: the tasks (a mask over tasks) and the partner agents.
    ``seen``, when given, gathers the tasks the pool bids could have inserted (:mod:`.memo`)."""

    tasks: np.ndarray
    agents: np.ndarray
    seen: np.ndarray | None = None
    raw: np.ndarray | None = None  # the bidder's path's detours (:func:`detours`), when known
    own: Own | None = None  # the bidder's path's tables, when kept


def nearest(problem: Problem, i: int, path: Sequence[int], count: int, raw: np.ndarray | None = None) -> np.ndarray:
    """The ``count`` tasks nearest to agent ``i``'s route (least insertion detour), as a mask: the
    only ones its bids take from others or the pool (a granular neighbourhood, as in PyVRP's local
    search). ``raw``: the path's :func:`detours`, when known."""
    if problem.n_tasks <= count:
        return np.ones(problem.n_tasks, dtype=bool)
    detour = (detours(problem, i, path) if raw is None else raw).min(axis=0)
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
    score: np.ndarray  # (N,) path scores (path_score)
    at: np.ndarray  # (M,) each held task's index in its holder's path (-1: unassigned)
    seg: Segments
    cut: Cuts
    refill: np.ndarray  # (M,) what the holder of a task gains by inserting a pool task in its place
    refill_with: np.ndarray  # (M,) that pool task (-1: none gains)


def view(problem: Problem, paths: Sequence[Sequence[int]], memo: ViewMemo | None = None) -> View:
    """The :class:`View` of ``paths`` (with a ``memo``, recomputing only the changed holders' parts)."""
    parts = []
    for h, path in enumerate(paths):
        key = tuple(path)
        part = memo.parts.get(h) if memo is not None else None
        if part is None or part.path != key:
            part = _part(problem, h, key)
            if memo is not None:
                memo.parts[h] = part
        parts.append(part)
    prev = np.full(problem.n_tasks, START, dtype=np.int64)
    nxt = np.full(problem.n_tasks, END, dtype=np.int64)
    value = np.zeros(problem.n_tasks)
    owner, at = np.full(problem.n_tasks, -1, dtype=np.int64), np.full(problem.n_tasks, -1, dtype=np.int64)
    for h, part in enumerate(parts):
        if part.path:
            cur = list(part.path)
            prev[cur], nxt[cur], value[cur], owner[cur] = part.prev, part.next, part.value, h
            at[cur] = np.arange(len(cur))
    length, score = np.array([part.length for part in parts]), np.array([part.score for part in parts])
    refill, refill_with = refills(
        problem, paths, owner, memo.refills if memo is not None and memo.keep_refills else None
    )
    seg = Segments(*(np.concatenate([p.seg[c] for p in parts]) for c in range(8)))
    cut = Cuts(*(np.concatenate([p.cut[c] for p in parts]) for c in range(9)))
    return View(owner, value, prev, nxt, length, score, at, seg, cut, refill, refill_with)
