"""The exact optimum of small scenarios: Held-Karp per agent, then a subset DP across agents.

1. For each agent ``i``, Held-Karp (Bellman 1962; Held and Karp 1962) over task subsets:
   ``g[S, j]`` is the shortest path from the agent's start that visits exactly ``S`` and ends at
   ``j``; ``cost(S) = min_j g[S, j] + dist_te[i, j]`` (``dist_te`` is 0 for open paths) and the
   empty set costs ``dist_se[i]``. ``Theta_i(S) = sum reward(S) - epd_i * cost(S)``, or ``-inf``
   when ``S`` breaks the energy budget (same tolerance as :func:`scoring.path_problems`), the
   capacity or the capability. The shortest order is also the cheapest in energy, so it decides
   feasibility too. ``O(2^M M^2)`` per agent, vectorised over subsets of equal size.
2. Across agents: ``f_a(S) = max_{T subset of S} f_{a-1}(S minus T) + Theta_a(T)``, evaluated for
   all ``3^M`` pairs ``(S, T)`` at once per agent with ``np.maximum.reduceat``. The optimum is
   ``max_S f_{N-1}(S)`` (tasks outside ``S`` stay unassigned); backtracking recovers each agent's
   set and Held-Karp its order. ``O(N 3^M)`` time, ``O(3^M)`` memory.

The empty path always counts as a choice (even when its start -> end leg alone breaks the budget,
in which case no path of that agent is feasible), so a solution is always returned.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..core.errors import ScenarioError
from ..core.model import Problem, Scenario
from ..core.scoring import ENERGY_RTOL

#: Default (and recommended) upper bound on the number of tasks: 3^12 pairs is ~0.5 M.
MAX_TASKS = 12


@lru_cache(maxsize=4)
def _subsets(m: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Membership bits ``(2^m, m)``, popcounts and the masks of each popcount layer."""
    masks = np.arange(1 << m, dtype=np.int64)
    bits = ((masks[:, None] >> np.arange(m)) & 1).astype(bool)
    size = bits.sum(axis=1)
    return bits, size, [masks[size == k] for k in range(m + 1)]


@lru_cache(maxsize=4)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All ``(S, T)`` with ``T`` a subset of ``S``, grouped by ``S``, and each group's offset."""
    s = np.zeros(1, dtype=np.int64)
    t = np.zeros(1, dtype=np.int64)
    for b in range(m):  # each task: outside S, in S but not T, or in T
        bit = np.int64(1 << b)
        s, t = np.concatenate([s, s | bit, s | bit]), np.concatenate([t, t, t | bit])
    order = np.argsort(s, kind="stable")
    s, t = s[order], t[order]
    starts = np.searchsorted(s, np.arange(1 << m, dtype=np.int64))
    return s, t, starts


def _held_karp(problem: Problem, i: int, layers: list[np.ndarray]) -> np.ndarray:
    """``g[S, j]``: shortest path from agent ``i``'s start over exactly ``S``, ending at ``j``."""
    m = problem.n_tasks
    single = np.int64(1) << np.arange(m, dtype=np.int64)
    g = np.full((1 << m, m), np.inf)
    g[single, np.arange(m)] = problem.dist_st[i]
    leg = problem.dist_tt.T[None, :, :]  # leg[0, j, l] = distance l -> j
    for masks in layers[2:]:
        prev = masks[:, None] ^ single[None, :]  # (K, j): S without j (a larger, unset set if j not in S)
        g[masks] = (g[prev] + leg).min(axis=2)
    return g


def _theta(problem: Problem, i: int, g: np.ndarray, bits: np.ndarray, size: np.ndarray) -> np.ndarray:
    """``Theta_i(S)`` for every subset ``S`` (``-inf`` when infeasible; the empty set always finite)."""
    cost = (g + problem.dist_te[i][None, :]).min(axis=1)
    cost[0] = problem.dist_se[i]
    energy = problem.epd[i] * cost
    theta = bits.astype(float) @ problem.reward - energy
    bad = energy > problem.energy[i] * (1 + ENERGY_RTOL) + 1e-9
    bad |= size > problem.capacity[i]
    bad |= bits[:, ~problem.eligible[i]].any(axis=1)
    bad[0] = False
    theta[bad] = -np.inf
    return theta


def _order(problem: Problem, i: int, g: np.ndarray, subset: int) -> list[int]:
    """The shortest execution order of ``subset`` for agent ``i``, recovered from ``g``."""
    if subset == 0:
        return []
    j = int(np.argmin(g[subset] + problem.dist_te[i]))
    rev = [j]
    while subset != 1 << j:
        subset ^= 1 << j
        j = int(np.argmin(g[subset] + problem.dist_tt[:, j]))
        rev.append(j)
    return rev[::-1]


def _split(thetas: list[np.ndarray], m: int) -> list[int]:
    """The optimal disjoint subsets, one per agent (the subset DP across agents and its backtrack)."""
    s, t, starts = _pairs(m)
    rest = s ^ t
    layers = [thetas[0]]
    for theta in thetas[1:]:
        layers.append(np.maximum.reduceat(layers[-1][rest] + theta[t], starts))
    held = int(np.argmax(layers[-1]))
    ends = np.append(starts[1:], len(s))
    sets = [0] * len(thetas)
    for a in range(len(thetas) - 1, 0, -1):
        seg = slice(starts[held], ends[held])
        k = int(np.argmax(layers[a - 1][rest[seg]] + thetas[a][t[seg]]))
        sets[a] = int(t[seg][k])
        held ^= sets[a]
    sets[0] = held
    return sets


def solve_exact(scn: Scenario, max_tasks: int = MAX_TASKS) -> list[list[int]]:
    """The allocation of maximum total score (docs/formats.md, "The problem"), by exhaustive DP.

    Parameters
    ----------
    scn : Scenario
        The scenario; at most ``max_tasks`` tasks.
    max_tasks : int
        Refuse larger scenarios (time ``O(N 3^M)``, memory ``O(3^M)``).

    Returns
    -------
    list[list[int]]
        One path per agent: task indices in execution order; tasks in no path stay unassigned.

    Raises
    ------
    ScenarioError
        When the scenario has more than ``max_tasks`` tasks.
    """
    m = scn.n_tasks
    if m > max_tasks:
        raise ScenarioError(
            "tasks", f"exact solver handles at most {max_tasks} tasks (got {m}); use another --algorithm"
        )
    if m == 0:
        return [[] for _ in scn.agents]
    problem = scn.problem
    bits, size, layers = _subsets(m)
    gs = [_held_karp(problem, i, layers) for i in range(problem.n_agents)]
    thetas = [_theta(problem, i, g, bits, size) for i, g in enumerate(gs)]
    sets = _split(thetas, m)
    return [_order(problem, i, g, subset) for i, (g, subset) in enumerate(zip(gs, sets))]
