"""ICBA, this project's "improved CBBA": CBBA followed by release-and-re-auction rounds.

The paper compares against an "improved CBBA" without defining it; this is our definition,
after performance-impact CBBA (Zhao, Wang, Chen, 2016: tasks are moved by their impact on the
team's score) and partial-replanning CBBA-PR (Buckman, Choi, How, 2019: only part of the
allocation is released and re-auctioned):

1. Run CBBA with the chosen heuristic; each agent then shortens its route by 2-opt (reversing a
   segment when that shortens the path; a shorter path is always still feasible).
2. Each agent releases its lowest-impact task — the task whose removal costs its path score
   ``Theta_i`` the least (its reward minus the energy its detour takes) — and every task whose
   impact is negative.
3. The released tasks and the unassigned ones are re-auctioned by CBBA among all agents, which
   keep their other tasks as fixed base paths and bid with H1 (the true marginal score).
4. The new allocation (routes again 2-opted) is kept while the team score rises strictly;
   otherwise stop (at most ``max_rounds`` rounds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.cbba import CbbaEngine
from ..core.model import Problem
from ..core.scoring import evaluate, path_score
from ..sim.simulator import SimConfig, SimOutcome, simulate


def removal_impacts(problem: Problem, i: int, path: Sequence[int]) -> np.ndarray:
    """How much agent i's path score drops when each task of its path is removed."""
    full = path_score(problem, i, path)
    return np.array([full - path_score(problem, i, [t for t in path if t != j]) for j in path])


def _leg(problem: Problem, i: int, a: int | None, b: int | None) -> float:
    """Distance between two stops of agent i's route; None is the start (as a) or the end (as b)."""
    if a is None and b is None:
        return float(problem.dist_se[i])
    if a is None:
        return float(problem.dist_st[i, b])
    if b is None:
        return float(problem.dist_te[i, a])  # zero for an open path
    return float(problem.dist_tt[a, b])


def two_opt(problem: Problem, i: int, path: Sequence[int]) -> list[int]:
    """Agent i's route improved by 2-opt until no segment reversal shortens it."""
    route = list(path)
    improved = True
    while improved:
        improved = False
        for a in range(len(route) - 1):
            for b in range(a + 1, len(route)):
                before = route[a - 1] if a else None
                after = route[b + 1] if b + 1 < len(route) else None
                old = _leg(problem, i, before, route[a]) + _leg(problem, i, route[b], after)
                new = _leg(problem, i, before, route[b]) + _leg(problem, i, route[a], after)
                if new < old - 1e-9:
                    route[a : b + 1] = route[a : b + 1][::-1]
                    improved = True
    return route


def improve(
    problem: Problem, first: SimOutcome, config: SimConfig, max_rounds: int = 20
) -> tuple[list[list[int]], int, list[SimOutcome]]:
    """Release-and-re-auction rounds from CBBA's outcome; returns paths, rounds kept, extra runs."""
    paths = [two_opt(problem, i, p) for i, p in enumerate(first.paths)]
    score = evaluate(problem, paths).score
    runs: list[SimOutcome] = []
    kept = 0
    for _ in range(max_rounds):
        released = np.ones(problem.n_tasks, dtype=bool)  # unassigned tasks are up for auction too
        for i, path in enumerate(paths):
            if path:
                impact = removal_impacts(problem, i, path)
                released[path] = impact < 0
                released[path[int(np.argmin(impact))]] = True
        base = [[j for j in p if not released[j]] for p in paths]
        engines = [CbbaEngine(problem, i, "H1", base_path=base[i], allowed=released) for i in range(problem.n_agents)]
        out = simulate(problem, "H1", config, engines=engines)
        runs.append(out)
        new_paths = [two_opt(problem, i, p) for i, p in enumerate(out.paths)]
        new_score = evaluate(problem, new_paths).score
        if not (out.converged and new_score > score + 1e-9):
            break
        paths, score, kept = new_paths, new_score, kept + 1
    return paths, kept, runs
