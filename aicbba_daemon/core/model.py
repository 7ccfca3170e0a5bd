"""The problem model of docs/formats.md ("The problem", "Scenario"): scenario dataclasses and their array form.

Loading and validation (``load_scenario``, ``loads_scenario``, ``scenario_from_dict``,
``scenario_warnings``) live in :mod:`.validate`, which builds these classes.

A :class:`Scenario` is the validated, immutable form of a scenario file. Its :attr:`Scenario.problem`
holds the numpy arrays (positions, budgets, distance matrices) every algorithm works on; they are
computed once per scenario and shared.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

SCENARIO_VERSION = 1
AGENT_FIELDS = ("id", "start", "end", "energy", "energy_per_distance", "capacity", "capabilities", "meta")
TASK_FIELDS = ("id", "position", "reward", "requires", "meta")
SCENARIO_FIELDS = ("version", "name", "agents", "tasks", "meta")
#: Largest accepted magnitude of a coordinate: squared distances and path sums stay finite.
MAX_COORDINATE = 1e9
#: Largest accepted reward, energy budget and energy per distance (sums over 10^6 tasks stay finite).
MAX_REWARD = 1e12
MAX_ENERGY = 1e15
MAX_ENERGY_PER_DISTANCE = 1e6
#: The most agents and tasks a scenario may hold (the generator draws no more, the loader takes no
#: more): the task-to-task distances are M x M float64 built through an M x M x dim temporary,
#: and the agent-task matrices N x M, so the largest scenario's arrays take about 0.4 GB.
MAX_AGENTS = 2_000
MAX_TASKS = 2_000


@dataclass(frozen=True)
class Agent:
    """A robot: where it starts (and must end, if ``end`` is set), its energy budget and limits.

    ``energy`` is ``math.inf`` when unlimited, ``capacity`` ``None`` when unlimited and
    ``capabilities`` ``None`` when the agent can do every task.
    """

    id: str
    start: tuple[float, ...]
    end: tuple[float, ...] | None = None
    energy: float = math.inf
    energy_per_distance: float = 1.0
    capacity: int | None = None
    capabilities: frozenset[str] | None = None
    meta: Any = None

    def can_do(self, task: Task) -> bool:
        """Whether the agent has the capability the task requires."""
        return task.requires is None or self.capabilities is None or task.requires in self.capabilities

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "start": list(self.start)}
        if self.end is not None:
            out["end"] = list(self.end)
        out["energy"] = None if math.isinf(self.energy) else self.energy
        out["energy_per_distance"] = self.energy_per_distance
        out["capacity"] = self.capacity
        if self.capabilities is not None:
            out["capabilities"] = sorted(self.capabilities)
        if self.meta is not None:
            out["meta"] = self.meta
        return out


@dataclass(frozen=True)
class Task:
    """A task at a position, worth ``reward``, doable only by agents with ``requires`` (if set)."""

    id: str
    position: tuple[float, ...]
    reward: float
    requires: str | None = None
    meta: Any = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "position": list(self.position), "reward": self.reward}
        if self.requires is not None:
            out["requires"] = self.requires
        if self.meta is not None:
            out["meta"] = self.meta
        return out


@dataclass(frozen=True)
class Problem:
    """Array form of a scenario, indexed by agent ``i`` in ``0..N-1`` and task ``j`` in ``0..M-1``.

    Unlimited energy is ``inf``; unlimited capacity is ``M``. ``dist_te`` and ``dist_se`` are zero
    for agents without an ``end`` (an open path has no return leg).
    """

    task_pos: np.ndarray  # (M, d)
    reward: np.ndarray  # (M,)
    start: np.ndarray  # (N, d)
    has_end: np.ndarray  # (N,) bool
    energy: np.ndarray  # (N,)
    epd: np.ndarray  # (N,) energy per distance
    capacity: np.ndarray  # (N,) int
    eligible: np.ndarray  # (N, M) bool
    dist_tt: np.ndarray  # (M, M)
    dist_st: np.ndarray  # (N, M)
    dist_te: np.ndarray  # (N, M)
    dist_se: np.ndarray  # (N,)
    end: np.ndarray  # (N, d): each agent's end (its start when it has none)

    @property
    def n_agents(self) -> int:
        return int(self.start.shape[0])

    @property
    def n_tasks(self) -> int:
        return int(self.task_pos.shape[0])


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: agents and tasks in 2-D or 3-D space (docs/formats.md, "Scenario")."""

    name: str
    agents: tuple[Agent, ...]
    tasks: tuple[Task, ...]
    meta: Any = None
    version: int = SCENARIO_VERSION
    _index: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    @property
    def dim(self) -> int:
        pts = [a.start for a in self.agents] + [t.position for t in self.tasks]
        return len(pts[0]) if pts else 2

    @cached_property
    def agent_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.agents)

    @cached_property
    def task_ids(self) -> tuple[str, ...]:
        return tuple(t.id for t in self.tasks)

    @cached_property
    def task_index(self) -> dict[str, int]:
        return {t: j for j, t in enumerate(self.task_ids)}

    @cached_property
    def agent_index(self) -> dict[str, int]:
        return {a: i for i, a in enumerate(self.agent_ids)}

    @cached_property
    def problem(self) -> Problem:
        return build_problem(self)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "version": self.version,
            "name": self.name,
            "agents": [a.to_json() for a in self.agents],
            "tasks": [t.to_json() for t in self.tasks],
        }
        if self.meta is not None:
            out["meta"] = self.meta
        return out

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2)


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances between the rows of ``a`` (n, d) and ``b`` (m, d)."""
    if a.size == 0 or b.size == 0:
        return np.zeros((a.shape[0], b.shape[0]))
    diff = a[:, None, :] - b[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _eligible(scn: Scenario) -> np.ndarray:
    """``[i, j]``: whether agent i can do task j (:meth:`Agent.can_do`), one column block per
    distinct requirement instead of one call per pair (50 x 200 is 10 000 calls per agent daemon)."""
    out = np.ones((scn.n_agents, scn.n_tasks), dtype=bool)
    needs: dict[str, list[int]] = {}
    for j, t in enumerate(scn.tasks):
        if t.requires is not None:
            needs.setdefault(t.requires, []).append(j)
    for req, cols in needs.items():
        able = [a.capabilities is None or req in a.capabilities for a in scn.agents]
        out[:, cols] = np.array(able, dtype=bool)[:, None]
    return out


def build_problem(scn: Scenario) -> Problem:
    """Compute the array form (and every distance matrix) of ``scn`` once."""
    d = scn.dim
    n, m = scn.n_agents, scn.n_tasks
    task_pos = np.array([t.position for t in scn.tasks], dtype=float).reshape(m, d)
    start = np.array([a.start for a in scn.agents], dtype=float).reshape(n, d)
    has_end = np.array([a.end is not None for a in scn.agents], dtype=bool)
    end = np.array([a.end if a.end is not None else a.start for a in scn.agents], dtype=float).reshape(n, d)
    dist_te = _pairwise(end, task_pos) * has_end[:, None]
    dist_se = np.linalg.norm(start - end, axis=1) * has_end if n else np.zeros(0)
    eligible = _eligible(scn)
    return Problem(
        task_pos=task_pos,
        reward=np.array([t.reward for t in scn.tasks], dtype=float),
        start=start,
        has_end=has_end,
        energy=np.array([a.energy for a in scn.agents], dtype=float),
        epd=np.array([a.energy_per_distance for a in scn.agents], dtype=float),
        capacity=np.array([m if a.capacity is None else min(a.capacity, m) for a in scn.agents], dtype=np.int64),
        eligible=eligible,
        dist_tt=_pairwise(task_pos, task_pos),
        dist_st=_pairwise(start, task_pos),
        dist_te=dist_te,
        dist_se=dist_se,
        end=end,
    )


def relocated(
    problem: Problem, i: int, position: Sequence[float], energy: float, passed: Iterable[int] = ()
) -> Problem:
    """``problem`` as agent ``i`` sees it from where its robot reported itself: it starts at
    ``position`` with ``energy`` left, and the tasks it ``passed`` (finished) lie at that position,
    so a path that begins with them costs nothing until it leaves for its next task (their rewards
    still count). Only agent ``i``'s rows and the passed tasks' distances change; every other
    agent's view of the problem is the same."""
    pos = np.asarray(position, dtype=float).reshape(1, -1)
    here = _pairwise(pos, problem.task_pos)[0]  # from the position to every task
    home = float(np.linalg.norm(pos[0] - problem.end[i])) if problem.has_end[i] else 0.0
    gone = sorted(set(int(j) for j in passed))
    start, energy_ = problem.start.copy(), problem.energy.copy()
    start[i], energy_[i] = pos[0], energy
    dist_st, dist_te, dist_se = problem.dist_st.copy(), problem.dist_te.copy(), problem.dist_se.copy()
    dist_st[i], dist_se[i] = here, home
    dist_tt = problem.dist_tt
    if gone:
        dist_tt = dist_tt.copy()
        dist_tt[gone, :] = here
        dist_tt[:, gone] = here[:, None]
        dist_tt[np.ix_(gone, gone)] = 0.0
        dist_st[i, gone] = 0.0
        dist_te[i, gone] = home
    return replace(
        problem, start=start, energy=energy_, dist_st=dist_st, dist_te=dist_te, dist_se=dist_se, dist_tt=dist_tt
    )


__all__ = [
    "Agent",
    "Task",
    "Problem",
    "Scenario",
    "build_problem",
    "relocated",
    "SCENARIO_VERSION",
    "MAX_COORDINATE",
    "MAX_REWARD",
    "MAX_ENERGY",
    "MAX_ENERGY_PER_DISTANCE",
    "MAX_AGENTS",
    "MAX_TASKS",
]
