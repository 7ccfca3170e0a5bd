"""ICBA, this project's "improved CBBA": CBBA followed by release-and-re-auction rounds.

The paper compares against an "improved CBBA" without defining it; this is our definition,
after performance-impact CBBA (Zhao, Wang, Chen, 2016: tasks are moved by their impact on the
team's score) and partial-replanning CBBA-PR (Buckman, Choi, How, 2019: only part of the
allocation is released and re-auctioned):

1. Run CBBA with the chosen heuristic.
2. Each agent releases its lowest-impact task: the task whose removal costs its path score
   ``Theta_i`` the least (its reward minus the energy its detour takes).
3. The released tasks are re-auctioned by CBBA among all agents, which keep their other tasks as
   fixed base paths and bid with H1 (the true marginal score).
4. The new allocation is kept while the team score rises strictly; otherwise stop (at most
   ``max_rounds`` rounds).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..core.cbba import CbbaEngine
from ..core.model import Problem
from ..core.scoring import evaluate, path_score
from ..sim.simulator import SimConfig, SimOutcome, simulate


def removal_impacts(problem: Problem, i: int, path: Sequence[int]) -> np.ndarray:
    """How much agent i's path score drops when each task of its path is removed."""
    full = path_score(problem, i, path)
    return np.array([full - path_score(problem, i, [t for t in path if t != j]) for j in path])


def improve(problem: Problem, first: SimOutcome, config: SimConfig, max_rounds: int = 20) -> tuple[list[list[int]], int, list[SimOutcome]]:
    """Release-and-re-auction rounds from CBBA's outcome; returns paths, rounds kept, extra runs."""
    paths = [list(p) for p in first.paths]
    score = evaluate(problem, paths).score
    runs: list[SimOutcome] = []
    kept = 0
    for _ in range(max_rounds):
        released = np.zeros(problem.n_tasks, dtype=bool)
        for i, path in enumerate(paths):
            if path:
                released[path[int(np.argmin(removal_impacts(problem, i, path)))]] = True
        base = [[j for j in p if not released[j]] for p in paths]
        engines = [CbbaEngine(problem, i, "H1", base_path=base[i], allowed=released) for i in range(problem.n_agents)]
        out = simulate(problem, "H1", config, engines=engines)
        runs.append(out)
        new_score = evaluate(problem, out.paths).score
        if not (out.converged and new_score > score + 1e-9):
            break
        paths, score, kept = out.paths, new_score, kept + 1
    return paths, kept, runs
