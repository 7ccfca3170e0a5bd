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
    """SGA paths (task indices in execution order, one list per agent) under ``heuristic``."""
    check_heuristic(heuristic)
    n = problem.n_agents
    planners = [Planner(problem, i) for i in range(n)]
    free = np.ones(problem.n_tasks, dtype=bool)
    best = [_best(p, heuristic, free) for p in planners]
    while True:
        i = max(range(n), key=lambda a: (best[a][0], -a))
        value, j, pos = best[i]
        if value <= 0:
            break
        planners[i].insert(j, pos)
        free[j] = False
        for a in range(n):
            if a == i or best[a][1] == j:
                best[a] = _best(planners[a], heuristic, free)
    return [list(p.path) for p in planners]


def _best(planner: Planner, heuristic: str, free: np.ndarray) -> tuple[float, int, int]:
    """The agent's highest raw bid over free tasks: (value, task, position); value 0 when none."""
    c = np.where(free, planner.raw_scores(heuristic), 0.0)
    if not c.size:
        return 0.0, -1, 0
    j = int(np.argmax(c))
    return float(c[j]), j, planner.best_position(j)
