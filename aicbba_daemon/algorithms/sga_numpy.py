"""The SGA's numpy kernel: the fallback of ``_sga.c`` where no C compiler was there at install.

It assigns the same paths as the C kernel (the same float operations in the same order, the
same ties; ``tests/algorithms/test_sga.py`` holds both to the book SGA), in about six times the
time: a numpy step is 8-10 us of fixed per-call costs at 10 x 60 (docs/learned.md). How it
keeps the calls few (``sga`` describes the shared setup):

- All scores live in one (N, M) matrix with ``-inf`` where no bid is possible (task taken, not
  eligible, over budget). Its flat ``argmax`` is the step's winner: row-major order gives the
  lowest agent, then the lowest task, among equal best bids, which is SGA's tie rule. An agent
  at its capacity gets a row of ``-inf``. Beyond ``FLAT_ARGMAX_SIZE`` scores each agent's best
  bid is cached instead, an upper bound refreshed when its agent comes out on top.
- An agent's detour rows sit in slots of one array (``order`` maps path position to slot), so
  an insertion writes two rows and moves none; the least detours are one ``min`` over the rows
  while they are few (``FULL_MIN_SIZE``), else the two new rows are folded in and a full
  ``min`` is taken only when a task lost its only best row.
"""

from __future__ import annotations

import numpy as np

from ..core.heuristics import EPS
from ..core.model import Problem

#: Up to this many detour-row entries (rows x tasks), the least detours are one ``min`` over all rows.
FULL_MIN_SIZE = 8000
#: Up to this many scores (agents x tasks) each step's winner is one ``argmax`` over all of them;
#: beyond, each agent's best bid is cached and refreshed when its task has gone (not for H2: with
#: bare rewards as bids every agent's best is the same task, so all caches would go stale at once).
FLAT_ARGMAX_SIZE = 20_000
NEG = -np.inf


def run(
    problem: Problem, raw: np.ndarray, gain: np.ndarray, row0: np.ndarray, heuristic: str, paths: list[list[int]]
) -> None:
    """SGA under ``heuristic`` until no positive bid is left; fills ``paths`` (one empty list per
    agent). ``raw``: the scores with empty paths, ``-inf`` where no bid is possible; ``gain``:
    the rewards, ``-inf`` where an agent may never bid; ``row0``: each agent's first detour row
    (``sga.SgaSetup`` computes all three, as it does for the C kernel).

    One loop with local names: the kernel runs a few hundred steps per rollout, each costing a
    few microseconds, so attribute lookups and calls are a visible share of the time.
    """
    p = problem
    n, m = p.n_agents, p.n_tasks
    h2 = heuristic == "H2"
    both = np.stack((raw, gain))  # scores and gains, columns killed together
    raw, gain = both[0], both[1]
    best_d = row0.copy()
    dtt, item = list(p.dist_tt), p.dist_tt.item  # row views in lists: cheaper to index
    dst, dte, raws, gains, bests = list(p.dist_st), list(p.dist_te), list(raw), list(gain), list(best_d)
    full_min = FULL_MIN_SIZE
    rows: list[np.ndarray] = [np.empty(0)] * n
    order: list[list[int]] = [[0] for _ in range(n)]
    length = p.dist_se.tolist()
    energy, epd, cap = p.energy.tolist(), p.epd.tolist(), p.capacity.tolist()
    budgeted, has_end = np.isfinite(p.energy).tolist(), p.has_end.tolist()
    tmp = np.empty(m)
    add = np.add
    min_rows = np.minimum.reduce
    share = 4 + m // n
    lazy = n * m > FLAT_ARGMAX_SIZE and not h2  # H2: every agent's best is the same task
    if lazy:
        task = raw.argmax(axis=1)
        value = raw[np.arange(n), task]
    while True:
        if not lazy:
            i, j = divmod(int(raw.argmax()), m)  # the lowest agent, then task, among equal best bids
            if not raw.item(i, j) > 0:
                return
        else:
            i, j = _winner(raw, task, value)
            if i < 0:
                return
        path, rw, od = paths[i], rows[i], order[i]
        k = len(path)
        if k + 2 > len(rw):
            rw = rows[i] = _grow(rw, k, row0[i], cap[i], share)
        pos, slot = _best_position(rw, od, k, j)
        od.insert(pos + 1, k + 1)
        length[i] += rw.item(slot, j)
        r1 = rw[k + 1]  # the row out of j, into a new slot
        if pos < k:
            nxt = path[pos]
            add(dtt[j], dtt[nxt], out=r1)
            r1 -= item(j, nxt)
        elif has_end[i]:
            add(dtt[j], dte[i], out=r1)
            r1 -= dte[i].item(j)
        else:  # an open path's last leg leads nowhere
            r1[:] = dtt[j]
        if pos:  # the row into j, over the replaced row's slot
            from_prev, direct = dtt[path[pos - 1]], item(path[pos - 1], j)
        else:
            from_prev, direct = dst[i], dst[i].item(j)
        d, row, g = bests[i], raws[i], gains[i]
        if (k + 2) * m <= full_min:
            r0 = rw[slot]
            add(from_prev, dtt[j], out=r0)
            r0 -= direct
            min_rows(rw[: k + 2], axis=0, out=d)
        else:
            _fold(rw, k, slot, from_prev + dtt[j] - direct, d, g > NEG)
        path.insert(pos, j)
        both[:, :, j] = NEG
        if k + 1 >= cap[i]:
            row[:] = NEG
            if lazy:
                value[i] = NEG
            continue
        e = epd[i]
        de = d * e if e != 1.0 else d
        _rescore(heuristic, row, g, de, energy[i] - e * length[i] if budgeted[i] else None, tmp)
        if lazy:
            task[i] = t = row.argmax()
            value[i] = row[t]


def _best_position(rw: np.ndarray, od: list[int], k: int, j: int) -> tuple[int, int]:
    """Where task ``j`` goes in a path of ``k`` tasks: (the first best position in path order,
    the slot of the detour row it replaces), from the agent's detour rows ``rw``."""
    if k >= 16:
        pos = int(rw[od, j].argmin())
        return pos, od[pos]
    if k:
        col = rw[: k + 1, j].tolist()
        vals = [col[s] for s in od]
        pos = vals.index(min(vals))
        return pos, od[pos]
    return 0, 0


def _rescore(
    heuristic: str, row: np.ndarray, g: np.ndarray, de: np.ndarray, left: float | None, tmp: np.ndarray
) -> None:
    """Write an agent's new scores into ``row`` from its gains ``g`` and least detour energies
    ``de``; ``left`` is the energy left on its budget (None without a budget)."""
    if heuristic == "H2":
        row[:] = g
    elif heuristic == "H3":
        np.divide(g, np.maximum(de, EPS, out=tmp), out=row)
    else:
        np.subtract(g, de, out=row)
        if heuristic == "H4" and left is not None:
            row /= max(left, EPS)
    if left is not None:
        np.putmask(row, de > left, NEG)


def _winner(raw: np.ndarray, task: np.ndarray, value: np.ndarray) -> tuple[int, int]:
    """The step's (agent, task), or (-1, -1) when no bid is positive, from each agent's cached best.

    A cached best is an upper bound (a row only loses tasks between its agent's wins), and exact
    while its task is still there: the highest cache that is exact wins, the lowest agent first.
    """
    while True:
        i = int(value.argmax())
        v = value[i]
        if not v > 0:
            return -1, -1
        j = int(task[i])
        if raw[i, j] == v:
            return i, j
        task[i] = t = raw[i].argmax()
        value[i] = raw[i, t]


def _grow(rw: np.ndarray, k: int, row0: np.ndarray, cap: int, share: int) -> np.ndarray:
    """Agent rows with room for ``k + 2``; the first time, room for about ``share`` tasks and row 0."""
    if not len(rw):
        out = np.empty((min(cap, share) + 2, row0.shape[0]))
        out[0] = row0
        return out
    out = np.empty((2 * len(rw), rw.shape[1]))
    out[: k + 1] = rw[: k + 1]
    return out


def _fold(rw: np.ndarray, k: int, slot: int, r0: np.ndarray, d: np.ndarray, live: np.ndarray) -> None:
    """Put ``r0`` (the row into the new stop) over ``slot`` and update the least detours ``d``.

    The row out of the new stop is already in slot ``k + 1``. Only the ``live`` tasks (those the
    agent may still bid on) whose only best row was replaced are rescored over every row: the
    others' least detours stay finite, and their scores are ``-inf`` whatever they are.
    """
    low = np.minimum(r0, rw[k + 1])
    stale = ((rw[slot] == d) & (low > d) & live).nonzero()[0]
    rw[slot] = r0
    np.minimum(d, low, out=d)
    if 8 * stale.size >= d.shape[0]:
        np.minimum.reduce(rw[: k + 2], axis=0, out=d)
    elif stale.size:
        d[stale] = np.minimum.reduce(np.take(rw[: k + 2], stale, axis=1), axis=0)
