"""The problem model of CONTRACT.md sections 1-2: scenario dataclasses, JSON loading, validation.

A :class:`Scenario` is the validated, immutable form of a scenario file. Its :attr:`Scenario.problem`
holds the numpy arrays (positions, budgets, distance matrices) every algorithm works on; they are
computed once per scenario and shared.
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ScenarioError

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

    def can_do(self, task: "Task") -> bool:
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

    @property
    def n_agents(self) -> int:
        return int(self.start.shape[0])

    @property
    def n_tasks(self) -> int:
        return int(self.task_pos.shape[0])


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: agents and tasks in 2-D or 3-D space (CONTRACT.md section 2)."""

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
        out: dict[str, Any] = {"version": self.version, "name": self.name,
                               "agents": [a.to_json() for a in self.agents],
                               "tasks": [t.to_json() for t in self.tasks]}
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
    eligible = np.array([[a.can_do(t) for t in scn.tasks] for a in scn.agents], dtype=bool).reshape(n, m)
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
    )


# --------------------------------------------------------------------------- validation


def _check_fields(obj: Mapping[str, Any], known: Sequence[str], where: str) -> None:
    for key in obj:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (known: {', '.join(known)})"
            raise ScenarioError(f"{where}.{key}" if where else key, f"unknown field{hint}")


def _number(value: Any, where: str, *, minimum: float | None = None, positive: bool = False,
            maximum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(where, f"must be a number (got {json.dumps(value)})")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ScenarioError(where, f"must be a finite number (got {value})")
    if minimum is not None and x < minimum:
        raise ScenarioError(where, f"must be >= {minimum:g} (got {value})")
    if positive and x <= 0:
        raise ScenarioError(where, f"must be > 0 (got {value})")
    if maximum is not None and abs(x) > maximum:
        raise ScenarioError(where, f"must be at most {maximum:g} in magnitude (got {value})")
    return x


def _point(value: Any, where: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
        raise ScenarioError(where, f"must be a list of 2 or 3 numbers (got {json.dumps(value)})")
    return tuple(_number(v, f"{where}[{k}]", maximum=MAX_COORDINATE) for k, v in enumerate(value))


def _ident(value: Any, where: str, seen: set[str]) -> str:
    if not isinstance(value, str) or not value:
        raise ScenarioError(where, f"must be a non-empty string (got {json.dumps(value)})")
    if value in seen:
        raise ScenarioError(where, f"duplicate id '{value}'")
    seen.add(value)
    return value


def _parse_agent(raw: Any, where: str, seen: set[str]) -> Agent:
    if not isinstance(raw, dict):
        raise ScenarioError(where, "must be an object")
    _check_fields(raw, AGENT_FIELDS, where)
    for req in ("id", "start"):
        if req not in raw:
            raise ScenarioError(f"{where}.{req}", "missing required field")
    energy = raw.get("energy")
    capacity = raw.get("capacity")
    if capacity is not None and (isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 0):
        raise ScenarioError(f"{where}.capacity", f"must be a non-negative integer or null (got {json.dumps(capacity)})")
    caps = raw.get("capabilities")
    if caps is not None and (not isinstance(caps, list) or not all(isinstance(c, str) for c in caps)):
        raise ScenarioError(f"{where}.capabilities", "must be a list of strings")
    return Agent(
        id=_ident(raw["id"], f"{where}.id", seen),
        start=_point(raw["start"], f"{where}.start"),
        end=None if raw.get("end") is None else _point(raw["end"], f"{where}.end"),
        energy=math.inf if energy is None else _number(energy, f"{where}.energy", minimum=0, maximum=MAX_ENERGY),
        energy_per_distance=_number(raw.get("energy_per_distance", 1.0), f"{where}.energy_per_distance",
                                    positive=True, maximum=MAX_ENERGY_PER_DISTANCE),
        capacity=capacity,
        capabilities=None if caps is None else frozenset(caps),
        meta=raw.get("meta"),
    )


def _parse_task(raw: Any, where: str, seen: set[str]) -> Task:
    if not isinstance(raw, dict):
        raise ScenarioError(where, "must be an object")
    _check_fields(raw, TASK_FIELDS, where)
    for req in ("id", "position", "reward"):
        if req not in raw:
            raise ScenarioError(f"{where}.{req}", "missing required field")
    requires = raw.get("requires")
    if requires is not None and not isinstance(requires, str):
        raise ScenarioError(f"{where}.requires", "must be a string or null")
    return Task(
        id=_ident(raw["id"], f"{where}.id", seen),
        position=_point(raw["position"], f"{where}.position"),
        reward=_number(raw["reward"], f"{where}.reward", minimum=0, maximum=MAX_REWARD),
        requires=requires,
        meta=raw.get("meta"),
    )


def scenario_from_dict(raw: Any) -> Scenario:
    """Validate a decoded scenario document; raise :class:`ScenarioError` naming the bad field."""
    if not isinstance(raw, dict):
        raise ScenarioError("scenario", "must be a JSON object")
    _check_fields(raw, SCENARIO_FIELDS, "")
    if "version" not in raw:
        raise ScenarioError("version", f"missing required field (expected {SCENARIO_VERSION})")
    if raw["version"] != SCENARIO_VERSION or isinstance(raw["version"], bool):
        raise ScenarioError("version", f"unknown version {json.dumps(raw['version'])} (supported: {SCENARIO_VERSION})")
    name = raw.get("name", "scenario")
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError("name", f"must be a non-empty string (got {json.dumps(name)})")
    for key in ("agents", "tasks"):
        if not isinstance(raw.get(key), list):
            raise ScenarioError(key, "must be a list")
    if not raw["agents"]:
        raise ScenarioError("agents", "must hold at least one agent")
    agent_seen: set[str] = set()
    task_seen: set[str] = set()
    agents = tuple(_parse_agent(a, f"agents[{i}]", agent_seen) for i, a in enumerate(raw["agents"]))
    tasks = tuple(_parse_task(t, f"tasks[{j}]", task_seen) for j, t in enumerate(raw["tasks"]))
    for j, t in enumerate(tasks):
        if t.id in agent_seen:
            raise ScenarioError(f"tasks[{j}].id",
                                f"'{t.id}' is also an agent id (ids are unique across agents and tasks)")
    _check_dims(agents, tasks)
    _check_reachable_end(agents)
    return Scenario(name=name, agents=agents, tasks=tasks, meta=raw.get("meta"))


def scenario_warnings(scn: Scenario) -> list[str]:
    """Legal but suspicious content, one line each: tasks that no agent has the capability for."""
    needs: dict[str, list[str]] = {}
    for t in scn.tasks:
        if t.requires is not None and not any(a.can_do(t) for a in scn.agents):
            needs.setdefault(t.requires, []).append(t.id)
    return [f"no agent has the capability '{cap}' that task{'s' if len(ids) > 1 else ''} {', '.join(ids)} "
            f"require{'' if len(ids) > 1 else 's'}: {'they' if len(ids) > 1 else 'it'} will stay unassigned"
            for cap, ids in needs.items()]


def _check_reachable_end(agents: Sequence[Agent]) -> None:
    """An agent whose budget cannot even cover start -> end has no feasible plan at all."""
    for i, a in enumerate(agents):
        if a.end is not None and math.isfinite(a.energy):
            need = a.energy_per_distance * math.dist(a.start, a.end)
            if need > a.energy * (1 + 1e-9) + 1e-9:
                raise ScenarioError(f"agents[{i}].energy", f"budget {a.energy:g} cannot cover start -> end ({need:g})")


def _check_dims(agents: Sequence[Agent], tasks: Sequence[Task]) -> None:
    dim = len(agents[0].start)
    points = [(f"agents[{i}].start", a.start) for i, a in enumerate(agents)]
    points += [(f"agents[{i}].end", a.end) for i, a in enumerate(agents) if a.end is not None]
    points += [(f"tasks[{j}].position", t.position) for j, t in enumerate(tasks)]
    for where, p in points:
        if len(p) != dim:
            raise ScenarioError(where, f"has {len(p)} coordinates but agents[0].start has {dim} (mixed 2-D/3-D)")


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ScenarioError(key, "duplicate key in one JSON object")
        out[key] = value
    return out


def loads_scenario(text: str) -> Scenario:
    """Parse and validate scenario JSON text."""
    try:
        # NaN/Infinity tokens parse to floats so that validation names the field holding them
        raw = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as exc:
        raise ScenarioError("scenario", f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError("scenario", f"invalid JSON: {str(exc).splitlines()[0]}") from None
    return scenario_from_dict(raw)


def load_scenario(path: str | Path) -> Scenario:
    """Read, parse and validate a scenario file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # tolerate a byte-order mark
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError("file", f"cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    return loads_scenario(text)
