"""Sequential greedy assignment (SGA), the centralised reference of Choi, Brunet, How 2009 (Section IV).

Repeatedly give the (agent, task) pair with the highest bid over all agents, given the paths built
so far, to that agent at its best insertion position; stop when no pair has a positive bid.
Ties go to the lower agent index, then the lower task index, as in CBBA. With DMG scores CBBA
reaches exactly this assignment (Theorem 1).
"""

from __future__ import annotations

import numpy as np

from ..core.bundle import Planner
from ..core.heuristics import check_heuristic
from ..core.model import Problem


def solve_greedy(problem: Problem, heuristic: str) -> list[list[int]]:
    """SGA paths (task indices in execution order, one list per agent) under ``heuristic``.

    An agent's raw scores change only when its own path does, so they are cached per agent and
    only the winner's are recomputed each step; the others just lose the task just taken.
    """
    check_heuristic(heuristic)
    n = problem.n_agents
    planners = [Planner(problem, i) for i in range(n)]
    free = np.ones(problem.n_tasks, dtype=bool)
    raw = [p.raw_scores(heuristic) for p in planners]
    best = [_best(r, free) for r in raw]
    while True:
        i = max(range(n), key=lambda a: (best[a][0], -a))
        value, j = best[i]
        if value <= 0:
            break
        planners[i].insert(j, planners[i].best_position(j))
        free[j] = False
        raw[i] = planners[i].raw_scores(heuristic)
        for a in range(n):
            if a == i or best[a][1] == j:
                best[a] = _best(raw[a], free)
    return [list(p.path) for p in planners]


def _best(raw: np.ndarray, free: np.ndarray) -> tuple[float, int]:
    """The agent's highest raw bid over free tasks: (value, task); value 0 when none."""
    if not raw.size:
        return 0.0, -1
    c = np.where(free, raw, 0.0)
    j = int(np.argmax(c))
    return float(c[j]), j
