"""A lean sequential greedy assignment (SGA) kernel: the learned selector's four rollouts.

:func:`sga_paths` assigns exactly what the Planner-based SGA assigns (``core.bundle.Planner``:
the same float operations in the same order, the same ties); :func:`sga_scores` scores each
heuristic's rollout as ``sum(core.scoring.path_score)`` does, bit for bit.

Two kernels do the assigning, with the same paths: ``_sga.c`` (``NATIVE``), which setup.py
builds when a C compiler is there and which runs every heuristic of a call in one C call, and
``_run`` below in numpy, which is used without it. At 10 x 60 a numpy step is 8-10 us of fixed
per-call costs (about 14 calls of 0.3-1.3 us), which is why C: the four rollouts then take a
sixth of the time (docs/learned.md). What makes the numpy kernel cheaper than the Planner
(about 8-12 numpy calls per assignment instead of 25-30), and what the C kernel does alike:

- Whatever does not depend on the heuristic is computed once for all of them
  (:class:`SgaSetup`): every agent's first detour row ``dist_st + dist_te - dist_se`` as one
  (N, M) array and its energy, and the rewards with ``-inf`` where an agent may never bid.
- All scores live in one (N, M) matrix with ``-inf`` where no bid is possible (task taken, not
  eligible, over budget). Its flat ``argmax`` is the step's winner: row-major order gives the
  lowest agent, then the lowest task, among equal best bids, which is SGA's tie rule. The
  Planner's 0 for an impossible bid never wins either (a bid must be positive), so the
  winners are the same. An agent at its capacity gets a row of ``-inf``. (C: each agent's
  first best is cached, an upper bound refreshed when its agent comes out on top.)
- An agent's detour rows sit in slots of one array (``order`` maps path position to slot), so
  an insertion writes two rows and moves none; the least detours are one ``min`` over the rows
  while they are few (``FULL_MIN_SIZE``), else the two new rows are folded in and a full
  ``min`` is taken only when a task lost its only best row. (C: always folded.)
- A path's score is summed in Python floats while the path is shorter than numpy's pairwise
  summation block (8), which numpy sums in the same order; longer paths go to ``path_score``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..core.catalog import HEURISTICS
from ..core.heuristics import EPS, check_heuristic
from ..core.model import Problem
from ..core.scoring import path_score

NATIVE: ModuleType | None
try:  # built by setup.py when a C compiler is there
    from . import _sga as NATIVE
except ImportError:  # pragma: no cover - the numpy kernel below assigns the same paths
    NATIVE = None

#: Up to this many detour-row entries (rows x tasks), the least detours are one ``min`` over all rows.
FULL_MIN_SIZE = 8000
#: numpy sums fewer than this many floats one after the other (its pairwise block is 8 wide).
SEQUENTIAL_SUM = 8
#: Up to this many scores (agents x tasks) each step's winner is one ``argmax`` over all of them;
#: beyond, each agent's best bid is cached and refreshed when its task has gone (not for H2: with
#: bare rewards as bids every agent's best is the same task, so all caches would go stale at once).
FLAT_ARGMAX_SIZE = 20_000
NEG = -np.inf
#: The C kernel's heuristic codes.
CODES = {"H1": 1, "H2": 2, "H3": 3, "H4": 4}


@dataclass(frozen=True)
class SgaSetup:
    """The heuristic-independent start of SGA, shared by the rollouts of every heuristic.

    ``row0[i]``: agent i's detour row with an empty path; ``de0 = row0 * epd`` its energy;
    ``gain``: the rewards, ``-inf`` where agent i may never bid (not eligible, capacity 0);
    ``left0[i]``: the energy left with an empty path (``inf`` without a budget).
    """

    problem: Problem
    row0: np.ndarray
    de0: np.ndarray
    gain: np.ndarray
    left0: np.ndarray

    @classmethod
    def of(cls, problem: Problem) -> SgaSetup:
        p = problem
        row0 = (p.dist_st + p.dist_te) - p.dist_se[:, None]  # open paths: dist_te = dist_se = 0
        ok = p.eligible & (p.capacity >= 1)[:, None]
        return cls(
            problem=p,
            row0=row0,
            de0=row0 * p.epd[:, None],
            gain=np.where(ok, p.reward[None, :], NEG),
            left0=p.energy - p.epd * p.dist_se,
        )

    def scores(self, heuristic: str) -> np.ndarray:
        """(N, M) raw scores with empty paths, ``-inf`` where no bid is possible."""
        de0, gain = self.de0, self.gain
        if heuristic == "H1":
            c = gain - de0
        elif heuristic == "H2":
            c = gain.copy()
        elif heuristic == "H3":
            c = gain / np.maximum(de0, EPS)
        else:
            denom = np.where(np.isinf(self.left0), 1.0, np.maximum(self.left0, EPS))
            c = (gain - de0) / denom[:, None]
        c[de0 > self.left0[:, None]] = NEG
        return c


def kernel_name() -> str:
    """``"c"`` when the rollouts run on ``_sga.c``, ``"numpy"`` when it was not built."""
    return "numpy" if NATIVE is None else "c"


def sga_paths(problem: Problem, heuristic: str, setup: SgaSetup | None = None) -> list[list[int]]:
    """SGA paths (task indices in execution order, one list per agent) under ``heuristic``."""
    check_heuristic(heuristic)
    if not (problem.n_tasks and problem.n_agents):
        return [[] for _ in range(problem.n_agents)]
    return _paths_of(setup or SgaSetup.of(problem), [heuristic])[0]


def _paths_of(setup: SgaSetup, heuristics: Sequence[str]) -> list[list[list[int]]]:
    """Each heuristic's SGA paths: in one call of the C kernel when it is built, else ``_run``."""
    p = setup.problem
    if NATIVE is None:
        out = []
        for h in heuristics:
            paths: list[list[int]] = [[] for _ in range(p.n_agents)]
            _run(setup, h, paths)
            out.append(paths)
        return out
    args = _native_args(setup, heuristics)
    NATIVE.run(*args)
    flat, plen = args[-2:]
    n, lanes = p.n_agents, len(heuristics)
    starts = np.concatenate(([0], np.cumsum(np.clip(p.capacity, 0, p.n_tasks))[:-1])).tolist()
    lanes_flat, lens = flat.reshape(lanes, -1).tolist(), plen.reshape(lanes, n).tolist()
    return [[lf[s : s + k] for s, k in zip(starts, ln)] for lf, ln in zip(lanes_flat, lens)]


def _native_args(setup: SgaSetup, heuristics: Sequence[str]) -> list:
    """``NATIVE.run``'s arguments for these rollouts, its outputs last: ``raw`` (each heuristic's
    scores with empty paths, overwritten), ``paths`` (room for min(capacity, M) tasks per agent and
    heuristic) and ``plen`` (each path's length)."""
    p = setup.problem
    n, m, lanes = p.n_agents, p.n_tasks, len(heuristics)
    room = int(np.clip(p.capacity, 0, m).sum())
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    return [
        n, m, EPS, np.array([CODES[h] for h in heuristics], dtype=np.int64),
        f64(p.dist_st), f64(p.dist_te), f64(p.dist_tt), f64(setup.row0), f64(setup.gain),
        f64(p.dist_se), f64(p.energy), f64(p.epd),
        np.ascontiguousarray(p.capacity, dtype=np.int64), np.ascontiguousarray(p.has_end, dtype=np.uint8),
        np.stack([setup.scores(h) for h in heuristics]),
        np.empty(lanes * room, dtype=np.int64), np.empty(lanes * n, dtype=np.int64),
    ]  # fmt: skip


def sga_scores(problem: Problem, heuristics: Sequence[str] = HEURISTICS) -> np.ndarray:
    """The real score of each heuristic's SGA (``sum(path_score)``, bit for bit), in order.

    With every budget unlimited H4 equals H1 (``core.heuristics``), so its rollout is reused.
    """
    keys = ["H1" if h == "H4" and not np.isfinite(problem.energy).any() else h for h in heuristics]
    todo = list(dict.fromkeys(keys))
    for h in todo:
        check_heuristic(h)
    if problem.n_tasks and problem.n_agents:
        runs = _paths_of(SgaSetup.of(problem), todo)
    else:
        runs = [[[] for _ in range(problem.n_agents)]] * len(todo)
    done = {h: paths_score(problem, paths) for h, paths in zip(todo, runs)}
    return np.array([done[k] for k in keys], dtype=float)


def paths_score(problem: Problem, paths: Sequence[Sequence[int]]) -> float:
    """``sum(path_score(problem, i, path) for i, path in enumerate(paths))``, the same bits."""
    p = problem
    rewards, item = p.reward.tolist(), p.dist_tt.item
    total = 0.0
    for i, path in enumerate(paths):
        k = len(path)
        if k >= SEQUENTIAL_SUM:
            total += path_score(p, i, path)
            continue
        epd = float(p.epd[i])
        if not k:
            total += 0.0 - epd * float(p.dist_se[i])
            continue
        reward = legs = 0.0
        for j in path:
            reward += rewards[j]
        for a, b in zip(path, path[1:]):
            legs += item(a, b)
        length = (p.dist_st.item(i, path[0]) + legs) + p.dist_te.item(i, path[-1])
        total += reward - epd * length
    return total


def _run(setup: SgaSetup, heuristic: str, paths: list[list[int]]) -> None:
    """SGA until no positive bid is left; fills ``paths``.

    One loop with local names: the kernel runs a few hundred steps per rollout, each costing a
    few microseconds, so attribute lookups and calls are a visible share of the time.
    """
    p = setup.problem
    n, m = p.n_agents, p.n_tasks
    h2 = heuristic == "H2"
    both = np.stack((setup.scores(heuristic), setup.gain))  # scores and gains, columns killed together
    raw, gain = both[0], both[1]
    best_d = setup.row0.copy()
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
            rw = rows[i] = _grow(rw, k, setup.row0[i], cap[i], share)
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
