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

    An agent's raw scores change only when its own path does, so they are cached per agent (row
    ``raw[a]``, 0 on tasks already taken) and only the winner's are recomputed each step; the
    others just lose the task just taken. ``value[a]``, ``task[a]``: agent a's best free bid.
    """
    check_heuristic(heuristic)
    n, m = problem.n_agents, problem.n_tasks
    planners = [Planner(problem, i) for i in range(n)]
    if not m:
        return [[] for _ in range(n)]
    free = np.ones(m, dtype=bool)
    raw = np.array([p.raw_scores(heuristic) for p in planners]).reshape(n, m)
    task = raw.argmax(axis=1)
    value = raw[np.arange(n), task]
    while True:
        i = int(value.argmax())  # the lowest index among equal best bids
        if value[i] <= 0:
            break
        j = int(task[i])
        planners[i].insert(j, planners[i].best_position(j))
        free[j] = False
        raw[:, j] = 0.0
        raw[i] = np.where(free, planners[i].raw_scores(heuristic), 0.0)
        for a in (task == j).nonzero()[0].tolist() + [i]:
            task[a] = b = raw[a].argmax()
            value[a] = raw[a, b]
    return [list(p.path) for p in planners]
