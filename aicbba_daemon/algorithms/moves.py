"""The bids of the improvement phase (``improve.py``): what one agent may propose on agreed paths.

Each bid is evaluated on the round's :class:`.view.View` of the agreed paths. Every bid carries
the exact new paths and its exact gain in team score (docs/formats.md, "The problem"):

- **release**: drop the own task whose holding value is most negative;
- **segment relocation**: take 1 to :data:`SEGMENT_MAX` consecutive tasks of another agent's
  path and insert them as a block (either way round) where they cost least. The holder saves
  ``epd_h * saved``, the bidder spends ``epd_i * extra``; the rewards move with the tasks; a
  single task's holder may refill from the pool in its place (an ejection chain);
- **swap** and **replacement**: in ``exchange.py``;
- **cross exchange**: a block of 1-2 own tasks for a block of 1-2 of another agent's;
- **tail exchange** (2-opt*): swap the tails of two paths;
- **insertion chain**: unassigned tasks, the best insertion first, then the best next one even
  where a single one alone loses (a depot's round trip), the prefix of best total gain kept;
- **gathering**: the same chain, also taking one task from each of other holders.

The bids that take tasks from others consider only a :class:`.view.Scope`: the tasks nearest to
the bidder's route (:func:`.view.nearest`) and the partner agents.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, path_score
from .legs import END, Own, fits, grown, insertion, leg, place, stops
from .route import resequence
from .view import Scope, View, rows_of

#: Longest insertion chain one bid may carry.
CHAIN_MAX = 10
#: Whether an insertion chain's bid is re-sequenced before it is sent (its gain then counts the shorter
#: order). Off: the same scores on held-out seeds, and the accepted path is re-sequenced anyway.
RESEQUENCE_BIDS = False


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


def relocation(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best segment relocation: a block of another agent's path into its own."""
    near = scope.tasks
    seg = rows_of(known.seg, (known.seg.holder != i) & (near[known.seg.first] | near[known.seg.last]))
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
    ok = ok[:, None] & fits(problem, i, float(known.length[i]), extra)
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
        rest.insert(place(problem, h, rest, extra_task), extra_task)
        tasks += (extra_task,)
    return Move("relocate", i, tasks, float(gain[r, e]), tuple(new), h, tuple(rest))


def cross(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best cross exchange: a block of 1-2 own tasks for a block of 1-2 of another
    agent's, each in the other's place (the 1-for-1 case is :func:`swap`)."""
    seg = known.seg
    small = seg.size <= 2
    own = np.flatnonzero(small & (seg.holder == i))
    near = scope.tasks
    other = np.flatnonzero(small & (seg.holder != i) & (near[seg.first] | near[seg.last]) & scope.agents[seg.holder])
    if not len(own) or not len(other):
        return None
    af, al, ain, asz = (x[own][:, None] for x in (seg.first, seg.last, seg.inner, seg.size))
    bf, bl, bin_, bsz, bh = (x[other][None, :] for x in (seg.first, seg.last, seg.inner, seg.size, seg.holder))
    apr, anx, bpr, bnx = known.prev[af], known.next[al], known.prev[bf], known.next[bl]
    d_i = leg(problem, i, apr, bf) + bin_ + leg(problem, i, bl, anx)
    d_i = d_i - (leg(problem, i, apr, af) + ain + leg(problem, i, al, anx))
    d_h = leg(problem, bh, bpr, af) + ain + leg(problem, bh, al, bnx)
    d_h = d_h - (leg(problem, bh, bpr, bf) + bin_ + leg(problem, bh, bl, bnx))
    ki, kh = len(paths[i]), np.array([len(p) for p in paths])[bh]
    ok = ~((asz == 1) & (bsz == 1)) & (ki - asz + bsz <= problem.capacity[i]) & (kh - bsz + asz <= problem.capacity[bh])
    ok &= ~seg.blocked[other, i][None, :] & ~seg.blocked[own][:, bh[0]]
    ok &= fits(problem, i, float(known.length[i]), d_i)
    ok &= problem.epd[bh] * (known.length[bh] + d_h) <= problem.energy[bh] * (1 + ENERGY_RTOL) + 1e-9
    gain = np.where(ok, -problem.epd[i] * d_i - problem.epd[bh] * d_h, -np.inf)
    r, c = (int(x) for x in np.unravel_index(int(np.argmax(gain)), gain.shape))
    if not gain[r, c] > margin:
        return None
    h, a_at, a_n, b_at, b_n = int(bh[0, c]), int(seg.at[own[r]]), int(asz[r, 0]), int(seg.at[other[c]]), int(bsz[0, c])
    mine, theirs = list(paths[i]), list(paths[h])
    block_a, block_b = mine[a_at : a_at + a_n], theirs[b_at : b_at + b_n]
    new = mine[:a_at] + block_b + mine[a_at + a_n :]
    rest = theirs[:b_at] + block_a + theirs[b_at + b_n :]
    return Move("cross", i, tuple(block_a + block_b), float(gain[r, c]), tuple(new), h, tuple(rest))


def chain(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best insertion chain of unassigned tasks, if it gains."""
    path, free = paths[i], known.owner < 0
    if not free.any():
        if scope.seen is not None:
            scope.seen[:] = True  # any task the pool gains could be inserted
        return None
    base = float(known.score[i])
    current, best, best_gain = list(path), None, margin
    added: list[int] = []
    own = scope.own if scope.own is not None else Own(problem, i, path, scope.raw)
    raw, length, gain = own.raw, float(known.length[i]), 0.0
    for _ in range(CHAIN_MAX):
        detour, pos = insertion(problem, i, current, raw, length) if added else own.first()
        if scope.seen is not None:
            np.logical_or(scope.seen, np.isfinite(detour), out=scope.seen)
        step = np.where(free, problem.reward - problem.epd[i] * detour, -np.inf)
        j = int(np.argmax(step))
        if not np.isfinite(step[j]):
            break
        raw = grown(problem, i, current, raw, int(pos[j]), j)
        current.insert(int(pos[j]), j)
        free[j] = False
        added.append(j)
        length, gain = length + float(detour[j]), gain + float(step[j])
        if gain > best_gain:
            best, best_gain = (list(current), tuple(added)), gain
    if best is None:
        return None
    shorter = resequence(problem, i, best[0]) if RESEQUENCE_BIDS else best[0]
    return Move("insert", i, best[1], path_score(problem, i, shorter) - base, tuple(shorter))


def gather(
    problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float, scope: Scope
) -> Move | None:
    """Agent ``i``'s best gathering: an insertion chain that may also take tasks of other agents,
    one per holder, each beating its holder's holding value (less what the holder refills from
    the pool in its place); the prefix of best total gain kept (a CBBA bundle against the table)."""
    path, owner = paths[i], known.owner
    base = float(known.score[i])
    current, used = list(path), np.zeros(problem.n_tasks, dtype=bool)
    added: list[int] = []
    takeable = (owner >= 0) & (owner != i) & scope.tasks  # held tasks of holders not yet used
    pool = owner < 0
    theirs: dict[int, list[int]] = {}
    delta = 0.0  # the holders' change of score so far
    best, best_gain = None, margin
    own = scope.own if scope.own is not None else Own(problem, i, path, scope.raw)
    raw, length, mine = own.raw, float(known.length[i]), 0.0  # the bidder's length and change of score so far
    for _ in range(CHAIN_MAX):
        detour, pos = insertion(problem, i, current, raw, length) if added else own.first()
        if scope.seen is not None:
            np.logical_or(scope.seen, np.isfinite(detour), out=scope.seen)
        held = takeable & ~used
        refill_ok = (known.refill_with >= 0) & ~used[np.maximum(known.refill_with, 0)]
        other = np.where(held, np.where(refill_ok, known.refill, 0.0) - known.value, 0.0)
        step = np.where((pool & ~used) | held, problem.reward - problem.epd[i] * detour + other, -np.inf)
        j = int(np.argmax(step))
        if not np.isfinite(step[j]):
            break
        raw = grown(problem, i, current, raw, int(pos[j]), j)
        current.insert(int(pos[j]), j)
        used[j] = True
        added.append(j)
        length, mine = length + float(detour[j]), mine + float(problem.reward[j] - problem.epd[i] * detour[j])
        if owner[j] >= 0:
            h = int(owner[j])
            takeable &= owner != h
            rest = [t for t in paths[h] if t != j]
            if refill_ok[j]:
                extra = int(known.refill_with[j])
                rest.insert(place(problem, h, rest, extra), extra)
                used[extra] = True
                added.append(extra)
            theirs[h] = rest
            delta += path_score(problem, h, rest) - float(known.score[h])
        gain = mine + delta
        if gain > best_gain:
            best, best_gain = (list(current), tuple(added), {h: tuple(p) for h, p in theirs.items()}), gain
    if best is None or not best[2]:
        return None  # no held task: the plain chain covers it
    new = resequence(problem, i, best[0]) if RESEQUENCE_BIDS else best[0]
    gain = path_score(problem, i, new) - base
    gain += sum(path_score(problem, h, p) - float(known.score[h]) for h, p in best[2].items())
    return Move("gather", i, best[1], gain, tuple(new), more=tuple(sorted(best[2].items())))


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
    cut = rows_of(cut, me | close | empty)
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
    ok &= fits(problem, i, 0.0, new_i) & (problem.epd[hh] * new_h <= problem.energy[hh] * (1 + ENERGY_RTOL) + 1e-9)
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
