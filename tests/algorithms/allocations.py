"""Random feasible allocations for the improvement phase's tests (tests/algorithms is on sys.path)."""

from __future__ import annotations

import numpy as np

from aicbba_daemon.core.model import Problem
from aicbba_daemon.core.scoring import path_problems


def random_allocation(problem: Problem, rng: np.random.Generator, skip: float = 0.2) -> list[list[int]]:
    """A feasible, conflict-free allocation: tasks in random order, each left unassigned with
    probability ``skip``, else appended to a random agent whose path stays feasible (or left
    unassigned when none)."""
    paths: list[list[int]] = [[] for _ in range(problem.n_agents)]
    for j in rng.permutation(problem.n_tasks):
        if rng.random() < skip:
            continue
        for i in rng.permutation(problem.n_agents):
            if not path_problems(problem, int(i), [*paths[i], int(j)]):
                paths[i].append(int(j))
                break
    return paths
