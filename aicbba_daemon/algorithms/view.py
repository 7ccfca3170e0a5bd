"""What every agent derives from the agreed paths before it bids in the improvement phase.

A route's stops are task indices, :data:`START` and :data:`END`; :func:`leg` gives their
distances for any agent (``END`` is zero distance from every task of an open path). The
:class:`View` of a round (:func:`view`) holds each task's owner and **holding value** (how much
its holder's path score drops without it), the holders' refills from the pool, the path lengths,
and the tables of blocks (:class:`Segments`) and cut points (:class:`Cuts`) that the bids of
``moves.py`` evaluate at once; :func:`nearest` gives one bidder's granular neighbourhood.

Everything but the refills is a function of one holder's path alone, and the refills of one
holder's path and the pool tasks it may take: a :class:`ViewMemo` keeps each holder's last part,
so a round recomputes only the parts of the paths (and pools) that changed.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_length

START, END = -1, -2
#: Longest block a segment relocation moves.
SEGMENT_MAX = 4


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


def _rows(problem: Problem, i: int, s: np.ndarray, cols: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    out, into = _rows(problem, i, s)
    return out[:-1] + into[1:] - leg(problem, i, s[:-1], s[1:])[:, None]


def grown(problem: Problem, i: int, path: Sequence[int], raw: np.ndarray, at: int, j: int) -> np.ndarray:
    """The :func:`detours` of ``path`` with task ``j`` inserted at index ``at``, from ``path``'s
    ``raw`` ones: only the edge ``j`` splits changes, into two."""
    s = stops(path)
    u, v = s[at], s[at + 1]
    (ru, rj, _), (_, tj, tv) = _rows(problem, i, np.array([u, j, v]))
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
    out, into = _rows(problem, i, s, np.array([j]))
    return int(np.argmin(out[:-1, 0] + into[1:, 0] - leg(problem, i, s[:-1], s[1:])))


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
    refills: dict[int, tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=dict
    )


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


def _refill(problem: Problem, h: int, path: Sequence[int], cand: np.ndarray) -> np.ndarray:
    """``(k, C)``: for each task of ``h``'s path, the gain of inserting each of ``cand`` (pool
    tasks) once the task is gone; ``-inf`` where it does not fit. Each column on its own."""
    k = len(path)
    s, c = stops(path), cand[None, :]
    out, into = _rows(problem, h, s, cand)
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


def refills(
    problem: Problem, paths: Sequence[Sequence[int]], owner: np.ndarray, memo: ViewMemo | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """For every held task, the best gain of its holder inserting one unassigned task into its path
    once the task is gone (an ejection chain's second link), and that task; 0 and -1 where none."""
    gain, task = np.zeros(problem.n_tasks), np.full(problem.n_tasks, -1, dtype=np.int64)
    pool = np.flatnonzero(owner < 0)
    for h, path in enumerate(paths):
        cand = pool[problem.eligible[h, pool]]
        if not len(path) or not len(cand):
            continue
        key, last = tuple(path), memo.refills.get(h) if memo is not None else None
        if last is not None and last[0] == key and np.array_equal(last[1], cand):  # all the same
            gain[last[3]], task[last[3]] = last[4], last[5]
            continue
        if last is not None and last[0] == key:  # the same path: only the new pool tasks' columns
            at = np.minimum(np.searchsorted(last[1], cand), len(last[1]) - 1)
            known = last[1][at] == cand
            score = np.empty((len(path), len(cand)))
            score[:, known] = last[2][:, at[known]]
            if not known.all():
                score[:, ~known] = _refill(problem, h, path, cand[~known])
        else:
            score = _refill(problem, h, path, cand)
        col = np.argmax(score, axis=1)
        top, best = score[np.arange(len(path)), col], cand[col]
        win, cur = top > 0, np.asarray(path, dtype=np.int64)
        gain[cur[win]], task[cur[win]] = top[win], best[win]
        if memo is not None:
            memo.refills[h] = (key, cand, score, cur[win], top[win], best[win])
    return gain, task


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
    refill, refill_with = refills(problem, paths, owner, memo)
    seg = Segments(*(np.concatenate([p.seg[c] for p in parts]) for c in range(8)))
    cut = Cuts(*(np.concatenate([p.cut[c] for p in parts]) for c in range(9)))
    return View(owner, value, prev, nxt, length, score, at, seg, cut, refill, refill_with)
