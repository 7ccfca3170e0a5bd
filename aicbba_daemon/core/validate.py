"""Validation of scenario documents (docs/formats.md, "Scenario"): every check names the offending field.

``scenario_from_dict`` turns a decoded document into a :class:`~.model.Scenario` or raises
:class:`~.errors.ScenarioError` (``"<field>: <problem>"``, one line); ``loads_scenario`` and
``load_scenario`` parse text and files first. ``scenario_warnings`` lists legal but suspicious
content. Re-exported by :mod:`.model`, where callers import them from.
"""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from .errors import ScenarioError
from .ids import chunk_problem
from .model import (
    AGENT_FIELDS,
    MAX_AGENTS,
    MAX_COORDINATE,
    MAX_ENERGY,
    MAX_ENERGY_PER_DISTANCE,
    MAX_REWARD,
    MAX_TASKS,
    SCENARIO_FIELDS,
    SCENARIO_VERSION,
    TASK_FIELDS,
    Agent,
    Scenario,
    Task,
)

__all__ = ["load_scenario", "loads_scenario", "scenario_from_dict", "scenario_warnings"]


def _check_fields(obj: Mapping[str, Any], known: Sequence[str], where: str) -> None:
    for key in obj:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (known: {', '.join(known)})"
            raise ScenarioError(f"{where}.{key}" if where else key, f"unknown field{hint}")


def _number(
    value: Any, where: str, *, minimum: float | None = None, positive: bool = False, maximum: float | None = None
) -> float:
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


def _agent_id(value: Any, where: str, seen: set[str]) -> str:
    """An agent id is also a key chunk and a file name (:mod:`.ids`): the same rule as the daemons'."""
    aid = _ident(value, where, seen)
    problem = chunk_problem(aid)
    if problem:
        raise ScenarioError(where, f"agent id {problem}")
    return aid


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
        id=_agent_id(raw["id"], f"{where}.id", seen),
        start=_point(raw["start"], f"{where}.start"),
        end=None if raw.get("end") is None else _point(raw["end"], f"{where}.end"),
        energy=math.inf if energy is None else _number(energy, f"{where}.energy", minimum=0, maximum=MAX_ENERGY),
        energy_per_distance=_number(
            raw.get("energy_per_distance", 1.0),
            f"{where}.energy_per_distance",
            positive=True,
            maximum=MAX_ENERGY_PER_DISTANCE,
        ),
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


T = TypeVar("T")


class ParseMemo:
    """The agents and tasks of the last scenario document parsed, by id, with their raw objects: a
    live mission's child repeats most of its parent's (docs/live.md), and an item equal to one
    already checked is that item again (its id is still checked unique, the whole scenario's
    checks still run). An agent daemon keeps one across its missions."""

    def __init__(self) -> None:
        self.agents: dict[str, tuple[dict[str, Any], Agent]] = {}
        self.tasks: dict[str, tuple[dict[str, Any], Task]] = {}


def _item(
    parse: Callable[[Any, str, set[str]], T],
    check_id: Callable[[Any, str, set[str]], str],
    known: dict[str, tuple[dict[str, Any], T]],
    raw: Any,
    where: str,
    seen: set[str],
) -> T:
    """``parse(raw, where, seen)``, or the item parsed before from an object equal to ``raw``
    (its id checked unique by ``check_id``)."""
    key = raw.get("id") if isinstance(raw, dict) else None
    hit = known.get(key) if isinstance(key, str) else None
    if hit is None or hit[0] != raw:
        return parse(raw, where, seen)
    check_id(raw["id"], f"{where}.id", seen)
    return hit[1]


def scenario_from_dict(raw: Any, memo: ParseMemo | None = None) -> Scenario:
    """Validate a decoded scenario document; raise :class:`ScenarioError` naming the bad field
    (``memo``: items checked before need no second check, see :class:`ParseMemo`)."""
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
    for key, cap in (("agents", MAX_AGENTS), ("tasks", MAX_TASKS)):
        if len(raw[key]) > cap:
            raise ScenarioError(key, f"{len(raw[key])} {key}: more than {cap}, the most a scenario may hold")
    agent_seen: set[str] = set()
    task_seen: set[str] = set()
    memo_a, memo_t = (memo.agents, memo.tasks) if memo is not None else ({}, {})
    agents = tuple(
        _item(_parse_agent, _agent_id, memo_a, a, f"agents[{i}]", agent_seen) for i, a in enumerate(raw["agents"])
    )
    tasks = tuple(_item(_parse_task, _ident, memo_t, t, f"tasks[{j}]", task_seen) for j, t in enumerate(raw["tasks"]))
    for j, t in enumerate(tasks):
        if t.id in agent_seen:
            raise ScenarioError(
                f"tasks[{j}].id", f"'{t.id}' is also an agent id (ids are unique across agents and tasks)"
            )
    _check_dims(agents, tasks)
    _check_reachable_end(agents)
    if memo is not None:
        memo.agents = {a.id: (r, a) for r, a in zip(raw["agents"], agents)}
        memo.tasks = {t.id: (r, t) for r, t in zip(raw["tasks"], tasks)}
    return Scenario(name=name, agents=agents, tasks=tasks, meta=raw.get("meta"))


def scenario_warnings(scn: Scenario) -> list[str]:
    """Legal but suspicious content, one line each: tasks that no agent has the capability for."""
    needs: dict[str, list[str]] = {}
    for t in scn.tasks:
        if t.requires is not None and not any(a.can_do(t) for a in scn.agents):
            needs.setdefault(t.requires, []).append(t.id)
    return [
        f"no agent has the capability '{cap}' that task{'s' if len(ids) > 1 else ''} {', '.join(ids)} "
        f"require{'' if len(ids) > 1 else 's'}: {'they' if len(ids) > 1 else 'it'} will stay unassigned"
        for cap, ids in needs.items()
    ]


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
