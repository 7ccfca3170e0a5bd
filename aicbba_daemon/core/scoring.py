"""Scoring as docs/formats.md defines it ("The problem") and the result document ("Result").

Whatever heuristic drives the bids, an allocation is judged here: path score
``Theta_i = sum(rewards) - energy_per_distance_i * D_i``, the allocation's score is their sum.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

from .model import Problem, Scenario

#: Relative tolerance on energy budgets (floating-point sums of path legs).
ENERGY_RTOL = 1e-9


def path_length(problem: Problem, i: int, path: Sequence[int]) -> float:
    """Length D of agent ``i``'s path: start -> t1 -> ... -> tk (-> end when the agent has one)."""
    if not len(path):
        return float(problem.dist_se[i])
    p = np.asarray(path, dtype=np.int64)
    legs = problem.dist_st[i, p[0]] + problem.dist_tt[p[:-1], p[1:]].sum() + problem.dist_te[i, p[-1]]
    return float(legs)


def path_score(problem: Problem, i: int, path: Sequence[int]) -> float:
    """Theta_i: the rewards of the path's tasks minus the energy it uses."""
    return float(problem.reward[list(path)].sum()) - float(problem.epd[i]) * path_length(problem, i, path)


def path_problems(problem: Problem, i: int, path: Sequence[int]) -> list[str]:
    """Why agent ``i``'s path is infeasible (empty when feasible)."""
    out = []
    if len(path) > problem.capacity[i]:
        out.append(f"{len(path)} tasks > capacity {int(problem.capacity[i])}")
    bad = [j for j in path if not problem.eligible[i, j]]
    if bad:
        out.append(f"lacks the capability for tasks {bad}")
    energy = float(problem.epd[i]) * path_length(problem, i, path)
    if energy > problem.energy[i] * (1 + ENERGY_RTOL) + 1e-9:
        out.append(f"energy {energy:.6g} > budget {problem.energy[i]:.6g}")
    return out


@dataclass
class Evaluation:
    """The recomputed figures of an allocation (paths as task indices per agent)."""

    score: float
    total_distance: float
    average_distance: float
    tasks_assigned: int
    conflicts: int
    problems: list[str] = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return not self.problems


def evaluate(problem: Problem, paths: Sequence[Sequence[int]]) -> Evaluation:
    """Score, distances, conflicts and feasibility of ``paths`` (one list of task indices per agent)."""
    score = total = 0.0
    problems: list[str] = []
    owner: dict[int, int] = {}
    conflicts = 0
    for i, path in enumerate(paths):
        for j in path:
            if j in owner:
                conflicts += 1
                problems.append(f"task {j} held by agents {owner[j]} and {i}")
            owner[j] = i
        problems += [f"agent {i}: {p}" for p in path_problems(problem, i, path)]
        d = path_length(problem, i, path)
        total += d
        score += float(problem.reward[list(path)].sum()) - float(problem.epd[i]) * d
    n = max(1, problem.n_agents)
    return Evaluation(
        score=score,
        total_distance=total,
        average_distance=total / n,
        tasks_assigned=len(owner),
        conflicts=conflicts,
        problems=problems,
    )


def paths_from_assignment(scn: Scenario, assignment: Mapping[str, Sequence[str]]) -> list[list[int]]:
    """Convert ``{agent_id: [task ids]}`` into task-index paths in agent order (unknown ids raise KeyError)."""
    for aid in assignment:
        if aid not in scn.agent_index:
            raise KeyError(f"unknown agent '{aid}'")
    return [[scn.task_index[t] for t in assignment.get(aid, [])] for aid in scn.agent_ids]


def assignment_from_paths(scn: Scenario, paths: Sequence[Sequence[int]]) -> dict[str, list[str]]:
    """Every agent id mapped to its task ids in execution order."""
    return {aid: [scn.task_ids[j] for j in path] for aid, path in zip(scn.agent_ids, paths)}


@dataclass
class Result:
    """The contract's result document (docs/formats.md) as a value; :meth:`to_json` gives the
    document. ``components`` (agent ids) is set when the agents split into several groups,
    ``predictions`` by ``ai-cbba``, ``scores`` by ``oracle``; ``verdict`` by ``solve``."""

    scenario: str
    algorithm: str
    heuristic: str | None
    assignment: dict[str, list[str]]
    score: float
    total_distance: float
    average_distance: float
    tasks_assigned: int
    converged: bool
    conflicts: int
    feasible: bool
    metrics: dict[str, Any]
    components: list[list[str]] | None = None
    predictions: dict[str, float] | None = None
    scores: dict[str, float] | None = None
    verdict: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The result document: every field in the contract's order, the unset optional ones left out."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) is not None or f.name in _ALWAYS
        }


_ALWAYS = frozenset(f.name for f in fields(Result) if f.default is MISSING)


def score_paths(
    scn: Scenario,
    algorithm: str,
    heuristic: str | None,
    paths: Sequence[Sequence[int]],
    *,
    converged: bool = True,
    conflicts: int | None = None,
    metrics: Mapping[str, Any] | None = None,
) -> Result:
    """The result of ``paths``, with score and distances recomputed from them."""
    ev = evaluate(scn.problem, paths)
    return Result(
        scenario=scn.name,
        algorithm=algorithm,
        heuristic=heuristic,
        assignment=assignment_from_paths(scn, paths),
        score=ev.score,
        total_distance=ev.total_distance,
        average_distance=ev.average_distance,
        tasks_assigned=ev.tasks_assigned,
        converged=bool(converged),
        conflicts=ev.conflicts if conflicts is None else int(conflicts),
        feasible=ev.feasible,
        metrics=dict(metrics or {}),
    )


def make_result(
    scn: Scenario,
    algorithm: str,
    heuristic: str | None,
    paths: Sequence[Sequence[int]],
    *,
    converged: bool = True,
    conflicts: int | None = None,
    metrics: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The contract's result document of ``paths`` (:func:`score_paths`), with ``extra`` keys after."""
    out = score_paths(scn, algorithm, heuristic, paths, converged=converged, conflicts=conflicts, metrics=metrics)
    return {**out.to_json(), **(extra or {})}
