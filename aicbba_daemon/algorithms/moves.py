"""The bids of the improvement phase (``improve.py``): what one agent may propose on agreed paths.

A route's stops are task indices, :data:`START` and :data:`END`; :func:`leg` gives their
distances for any agent (``END`` is zero distance from every task of an open path). Every bid
carries the exact new paths and its exact gain in team score (docs/formats.md, "The problem"):

- **release**: drop the own task whose holding value is most negative;
- **segment relocation**: take 1 to :data:`SEGMENT_MAX` consecutive tasks of another agent's
  path and insert them as a block (either way round) where they cost least. The holder saves
  ``epd_h * saved``, the bidder spends ``epd_i * extra``; the rewards move with the tasks;
- **swap**: give one own task to another agent and take one of its tasks, each in the other's
  place;
- **insertion chain**: unassigned tasks, the best insertion first, then the best next one even
  where a single one alone loses (a depot's round trip), the prefix of best total gain kept.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_length, path_score
from .route import resequence

START, END = -1, -2
#: Longest block a segment relocation moves.
SEGMENT_MAX = 4
#: Longest insertion chain one bid may carry.
CHAIN_MAX = 10


@dataclass(frozen=True)
class Move:
    """One agent's bid: its new path (and the other agent's, when one is involved) and the gain."""

    kind: str
    agent: int
    tasks: tuple[int, ...]
    gain: float
    path: tuple[int, ...]
    holder: int | None = None
    holder_path: tuple[int, ...] | None = None
    more: tuple[tuple[int, tuple[int, ...]], ...] = ()  # further agents' new paths (a gathering)

    def changes(self) -> list[tuple[int, tuple[int, ...]]]:
        """Every agent this move touches, with its new path (the bidder first)."""
        out = [(self.agent, self.path)]
        if self.holder is not None and self.holder_path is not None:
            out.append((self.holder, self.holder_path))
        return out + list(self.more)


#: The last few problems' stop matrices (:func:`_stop_matrix`), by identity.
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


def _fits(problem: Problem, i: int, length: float, extra: np.ndarray) -> np.ndarray:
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
    ok = (
        problem.eligible[i] & (len(path) < problem.capacity[i]) & _fits(problem, i, path_length(problem, i, path), best)
    )
    ok[list(path)] = False
    return np.where(ok, best, np.inf), pos


def release(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Drop the own task of the most negative holding value, if it loses more than ``margin``."""
    path, value = paths[i], known.value
    if not path:
        return None
    j = min(path, key=lambda t: (value[t], t))
    if not -value[j] > margin:
        return None
    return Move("release", i, (j,), float(-value[j]), tuple(t for t in path if t != j))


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


def _rows(table: Any, keep: np.ndarray) -> Any:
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


def relocation(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best segment relocation: a block of another agent's path into its own."""
    near = scope.tasks
    seg = _rows(known.seg, (known.seg.holder != i) & (near[known.seg.first] | near[known.seg.last]))
    mine = seg.holder == i
    if mine.all():
        return None
    path = paths[i]
    s = stops(path)
    u, v = s[:-1][None, :], s[1:][None, :]
    first, last, inner = seg.first[:, None], seg.last[:, None], seg.inner[:, None]
    base = leg(problem, i, u, v)
    fwd = leg(problem, i, u, first) + inner + leg(problem, i, last, v) - base
    rev = leg(problem, i, u, last) + inner + leg(problem, i, first, v) - base
    extra = np.minimum(fwd, rev)
    ok = ~mine & ~seg.blocked[:, i] & (len(path) + seg.size <= problem.capacity[i])
    ok = ok[:, None] & _fits(problem, i, float(known.length[i]), extra)
    bonus = np.where(seg.size == 1, known.refill[seg.first], 0.0)[:, None]  # the holder refills
    gain = np.where(ok, seg.saved[:, None] + bonus - problem.epd[i] * extra, -np.inf)
    r, e = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[r, e] > margin:
        return None
    h, at, size = int(seg.holder[r]), int(seg.at[r]), int(seg.size[r])
    block = list(paths[h][at : at + size])
    if rev[r, e] < fwd[r, e]:
        block = block[::-1]
    new = list(path[:e]) + block + list(path[e:])
    rest = list(paths[h][:at]) + list(paths[h][at + size :])
    tasks = tuple(block)
    if bonus[r, 0] > 0:
        extra_task = int(known.refill_with[block[0]])
        detour, pos = insertion(problem, h, rest)
        rest.insert(int(pos[extra_task]), extra_task)
        tasks += (extra_task,)
    return Move("relocate", i, tasks, float(gain[r, e]), tuple(new), h, tuple(rest))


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
        ok = _fits(problem, h, 0.0, length[:, None] + best)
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


def swap(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best swap: one own task for one of another agent, each in the other's place."""
    path = paths[i]
    held = np.flatnonzero((known.owner >= 0) & (known.owner != i) & scope.tasks)
    if not path or not len(held):
        return None
    s = stops(path)
    pl, ll, nl = s[:-2][None, :], s[1:-1][None, :], s[2:][None, :]
    h = known.owner[held]
    j, pj, nj, hh = held[:, None], known.prev[held][:, None], known.next[held][:, None], h[:, None]
    d_i = leg(problem, i, pl, j) + leg(problem, i, j, nl) - leg(problem, i, pl, ll) - leg(problem, i, ll, nl)
    d_h = leg(problem, hh, pj, ll) + leg(problem, hh, ll, nj) - leg(problem, hh, pj, j) - leg(problem, hh, j, nj)
    ok = problem.eligible[i, held][:, None] & problem.eligible[hh, ll]
    ok &= _fits(problem, i, float(known.length[i]), d_i)
    ok &= problem.epd[hh] * (known.length[hh] + d_h) <= problem.energy[hh] * (1 + ENERGY_RTOL) + 1e-9
    gain = np.where(ok, -problem.epd[i] * d_i - problem.epd[hh] * d_h, -np.inf)
    r, c = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[r, c] > margin:
        return None
    take, give, other = int(held[r]), int(path[c]), int(h[r])
    new = [take if t == give else t for t in path]
    theirs = [give if t == take else t for t in paths[other]]
    return Move("swap", i, (take, give), float(gain[r, c]), tuple(new), other, tuple(theirs))


def replace(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best replacement: a task of the pool or of another agent (who loses its
    holding value) in the place of an own task, which returns to the pool (a full agent's trade)."""
    path = paths[i]
    cand = np.flatnonzero((known.owner != i) & problem.eligible[i] & scope.tasks)
    if not path or not len(cand):
        return None
    s = stops(path)
    pl, ll, nl = s[:-2][None, :], s[1:-1][None, :], s[2:][None, :]
    j = cand[:, None]
    d_i = leg(problem, i, pl, j) + leg(problem, i, j, nl) - leg(problem, i, pl, ll) - leg(problem, i, ll, nl)
    gain = problem.reward[j] - problem.reward[ll] - problem.epd[i] * d_i - known.value[j]
    gain = np.where(_fits(problem, i, float(known.length[i]), d_i), gain, -np.inf)
    r, c = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[r, c] > margin:
        return None
    take, give = int(cand[r]), int(path[c])
    h = int(known.owner[take])
    new = tuple(take if t == give else t for t in path)
    if h < 0:
        return Move("replace", i, (take, give), float(gain[r, c]), new)
    rest = tuple(t for t in paths[h] if t != take)
    return Move("replace", i, (take, give), float(gain[r, c]), new, h, rest)


def chain(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best insertion chain of unassigned tasks (re-sequenced), if it gains."""
    path, free = paths[i], known.owner < 0
    if not free.any():
        return None
    base = path_score(problem, i, path)
    current, best, best_gain, added = list(path), None, margin, []
    for _ in range(CHAIN_MAX):
        detour, pos = insertion(problem, i, current)
        step = np.where(free, problem.reward - problem.epd[i] * detour, -np.inf)
        j = int(np.argmax(step))
        if not np.isfinite(step[j]):
            break
        current.insert(int(pos[j]), j)
        free[j] = False
        added.append(j)
        gain = path_score(problem, i, current) - base
        if gain > best_gain:
            best, best_gain = (list(current), tuple(added)), gain
    if best is None:
        return None
    shorter = resequence(problem, i, best[0])
    return Move("insert", i, best[1], path_score(problem, i, shorter) - base, tuple(shorter))


def gather(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best gathering: an insertion chain that may also take tasks of other agents,
    one per holder, each beating its holder's holding value (less what the holder refills from
    the pool in its place); the prefix of best total gain kept (a CBBA bundle against the table)."""
    path, owner = paths[i], known.owner
    base = path_score(problem, i, path)
    current, added, used = list(path), [], np.zeros(problem.n_tasks, dtype=bool)
    used_by: set[int] = set()
    theirs: dict[int, list[int]] = {}
    best, best_gain = None, margin
    for _ in range(CHAIN_MAX):
        detour, pos = insertion(problem, i, current)
        held = (owner >= 0) & (owner != i) & scope.tasks & ~used
        held &= ~np.isin(owner, list(used_by)) if used_by else True
        refill_ok = (known.refill_with >= 0) & ~used[np.maximum(known.refill_with, 0)]
        other = np.where(held, np.where(refill_ok, known.refill, 0.0) - known.value, 0.0)
        step = np.where(((owner < 0) & ~used) | held, problem.reward - problem.epd[i] * detour + other, -np.inf)
        j = int(np.argmax(step))
        if not np.isfinite(step[j]):
            break
        current.insert(int(pos[j]), j)
        used[j] = True
        added.append(j)
        if owner[j] >= 0:
            h = int(owner[j])
            used_by.add(h)
            rest = [t for t in paths[h] if t != j]
            if refill_ok[j]:
                extra = int(known.refill_with[j])
                rest.insert(int(insertion(problem, h, rest)[1][extra]), extra)
                used[extra] = True
                added.append(extra)
            theirs[h] = rest
        gain = path_score(problem, i, current) - base
        gain += sum(path_score(problem, h, p) - path_score(problem, h, paths[h]) for h, p in theirs.items())
        if gain > best_gain:
            best, best_gain = (list(current), tuple(added), {h: tuple(p) for h, p in theirs.items()}), gain
    if best is None or not best[2]:
        return None  # no held task: the plain chain covers it
    mine = resequence(problem, i, best[0])
    gain = path_score(problem, i, mine) - base
    gain += sum(path_score(problem, h, p) - path_score(problem, h, paths[h]) for h, p in best[2].items())
    return Move("gather", i, best[1], gain, tuple(mine), more=tuple(sorted(best[2].items())))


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


def tails(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best tail exchange (2-opt*): it keeps its path before task ``a`` and takes
    another agent's tail from task ``b``; that agent gets ``i``'s tail."""
    cut = known.cut
    me = cut.holder == i
    near = scope.tasks
    close = (cut.before >= 0) & near[np.maximum(cut.before, 0)] | (cut.head >= 0) & near[np.maximum(cut.head, 0)]
    empty = (cut.before < 0) & (cut.head < 0) & scope.agents[cut.holder]  # an idle agent takes a tail
    cut = _rows(cut, me | close | empty)
    me = cut.holder == i
    other = ~me
    if not other.any():
        return None
    a, kh = cut.b[me][:, None], cut.k[other][None, :]
    ki = len(paths[i])
    hh = cut.holder[other][None, :]
    my_before, my_head, my_pre, my_suf = (x[me][:, None] for x in (cut.before, cut.head, cut.pre, cut.suf))
    before, head, pre, suf, last = (x[other][None, :] for x in (cut.before, cut.head, cut.pre, cut.suf, cut.last))
    my_last = cut.last[me][0]
    new_i = (
        my_pre
        + leg(problem, i, my_before, head)
        + suf
        + np.where(cut.b[other] < cut.k[other], leg(problem, i, last, END), 0.0)
    )
    new_h = pre + leg(problem, hh, before, my_head) + my_suf + np.where(a < ki, leg(problem, hh, my_last, END), 0.0)
    len_i, len_h = known.length[i], known.length[hh]
    gain = problem.epd[i] * (len_i - new_i) + problem.epd[hh] * (len_h - new_h)
    b = cut.b[other][None, :]
    ok = (a + kh - b <= problem.capacity[i]) & (b + ki - a <= problem.capacity[hh])
    ok &= (cut.unable[other, i][None, :] == 0) & (cut.unable[me][:, hh[0]] == 0)
    ok &= _fits(problem, i, 0.0, new_i) & (problem.epd[hh] * new_h <= problem.energy[hh] * (1 + ENERGY_RTOL) + 1e-9)
    ok &= ~((a == ki) & (b == kh))
    gain = np.where(ok, gain, -np.inf)
    r, c = np.unravel_index(int(np.argmax(gain)), gain.shape)
    if not gain[r, c] > margin:
        return None
    h, ar, bc = int(hh[0, c]), int(a[r, 0]), int(b[0, c])
    mine, theirs = list(paths[i]), list(paths[h])
    new = mine[:ar] + theirs[bc:]
    rest = theirs[:bc] + mine[ar:]
    return Move("tails", i, tuple(theirs[bc:] + mine[ar:]), float(gain[r, c]), tuple(new), h, tuple(rest))
