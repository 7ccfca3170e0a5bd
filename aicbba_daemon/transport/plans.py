"""An agent's plan, for any client (docs/protocol.md, "plan"): UTF-8 JSON on ``plan/<agent>``; and
its robot's progress (``progress/<agent>``: a task started or failed).

A plan is what a robot executes: the agent's mission, a ``revision`` that rises with every change
of what the plan says, whether the agent sees its swarm ``agreed`` (every live neighbour's digest
equal to its own), whether starts are on ``hold`` (start no new task: an agent of the mission is
silent), the ``digest`` of its (y, z), and its tasks in execution order with their positions,
rewards and states. JSON rather than the swarm's msgpack so that a
robot's stack (zenoh-c, zenoh-pico, a ROS bridge) reads it with any JSON parser. Decoding checks
everything (size cap first, types, ranges) and raises :class:`~.wirebase.WireError`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

from .wirebase import MAX_ID_LEN, MAX_MISSION_TASKS, SCHEMA_VERSION, WireError

#: A plan of 700 tasks with ids of 256 characters stays under this; a larger payload is refused
#: before it is parsed.
MAX_PLAN_BYTES = 256 * 1024
MAX_REVISION = 2**53
TASK_STATES = ("planned", "executing")


@dataclass(frozen=True)
class PlannedTask:
    """One task of a plan: its id, position, reward and state (``planned`` or ``executing``)."""

    id: str
    position: tuple[float, ...]
    reward: float
    state: str = "planned"


@dataclass(frozen=True, kw_only=True)
class Plan:
    """Agent ``agent``'s plan in ``mission``: ``tasks`` in execution order (see the module doc)."""

    agent: str
    mission: str
    revision: int
    agreed: bool
    digest: str
    tasks: tuple[PlannedTask, ...]
    hold: bool = False  # start no new task: an agent of the mission is silent, maybe cut off
    done: tuple[str, ...] = ()
    banked: float = 0.0
    finished: dict[str, str] = field(default_factory=dict)  # every finished task it knows: its agent
    at: tuple[float, ...] | None = None  # where its robot last reported itself (None: no report yet)
    energy: float | None = None  # the energy it reported left (None: no report, or unlimited)

    def to_json(self) -> dict[str, Any]:
        """The plan as its wire object (what :func:`encode_plan` writes)."""
        return {
            "v": SCHEMA_VERSION,
            "kind": "plan",
            "agent": self.agent,
            "mission": self.mission,
            "revision": self.revision,
            "agreed": self.agreed,
            "hold": self.hold,
            "digest": self.digest,
            "tasks": [
                {"id": t.id, "position": list(t.position), "reward": t.reward, "state": t.state} for t in self.tasks
            ],
            "done": list(self.done),
            "banked": self.banked,
            "finished": dict(self.finished),
            "at": None if self.at is None else list(self.at),
            "energy": self.energy,
        }


def encode_plan(plan: Plan) -> bytes:
    """The wire form of a plan (compact UTF-8 JSON)."""
    data = json.dumps(plan.to_json(), separators=(",", ":"), allow_nan=False).encode()
    if len(data) > MAX_PLAN_BYTES:
        raise WireError(f"plan: {len(data)} bytes, over the cap of {MAX_PLAN_BYTES}")
    return data


def _str(obj: dict[str, Any], key: str) -> str:
    val = obj.get(key)
    if not isinstance(val, str) or not 0 < len(val) <= MAX_ID_LEN:
        raise WireError(f"{key}: must be a string of 1..{MAX_ID_LEN} characters")
    return val


def _number(val: Any, field: str) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise WireError(f"{field}: must be a finite number")
    return float(val)


def _position(val: Any, field: str) -> tuple[float, ...]:
    if not isinstance(val, list) or not 1 <= len(val) <= 3:
        raise WireError(f"{field}: must be a list of 1..3 numbers")
    return tuple(_number(x, field) for x in val)


def _energy(val: Any) -> float | None:
    if val is None:
        return None
    left = _number(val, "energy")
    if left < 0:
        raise WireError("energy: must be a number >= 0 or null")
    return left


def _task(obj: Any, j: int) -> PlannedTask:
    if not isinstance(obj, dict):
        raise WireError(f"tasks[{j}]: must be an object")
    pos = _position(obj.get("position"), f"tasks[{j}].position")
    state = obj.get("state")
    if state not in TASK_STATES:
        raise WireError(f"tasks[{j}].state: must be one of {', '.join(TASK_STATES)}")
    return PlannedTask(
        id=_str(obj, "id"),
        position=pos,
        reward=_number(obj.get("reward"), f"tasks[{j}].reward"),
        state=state,
    )


def _json_message(data: bytes, kind: str, cap: int, noun: str) -> dict[str, Any]:
    """The JSON object of a message of ``kind``: size cap first, then JSON, kind and schema version."""
    if len(data) > cap:
        raise WireError(f"{kind}: {len(data)} bytes, over the cap of {cap}")
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, ValueError) as exc:
        raise WireError(f"{kind}: not JSON ({exc})") from None
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        raise WireError(f"kind: not {noun}")
    if obj.get("v") != SCHEMA_VERSION:
        raise WireError(f"v: unsupported schema version {obj.get('v')!r}")
    return obj


def decode_plan(data: bytes, *, agent: str | None = None) -> Plan:
    """Validate and decode a plan (``agent``: the agent its key names; another is refused)."""
    obj = _json_message(data, "plan", MAX_PLAN_BYTES, "a plan")
    rev, agreed, tasks = obj.get("revision"), obj.get("agreed"), obj.get("tasks")
    if isinstance(rev, bool) or not isinstance(rev, int) or not 0 < rev <= MAX_REVISION:
        raise WireError(f"revision: must be an integer in 1..{MAX_REVISION}")
    if not isinstance(agreed, bool):
        raise WireError("agreed: must be true or false")
    hold = obj.get("hold", False)
    if not isinstance(hold, bool):
        raise WireError("hold: must be true or false")
    if not isinstance(tasks, list) or len(tasks) > MAX_MISSION_TASKS:
        raise WireError(f"tasks: must be a list of at most {MAX_MISSION_TASKS}")
    done = obj.get("done", [])
    if not isinstance(done, list) or len(done) > MAX_MISSION_TASKS:
        raise WireError(f"done: must be a list of at most {MAX_MISSION_TASKS} task ids")
    if not all(isinstance(t, str) and 0 < len(t) <= MAX_ID_LEN for t in done):
        raise WireError(f"done: task ids must be strings of 1..{MAX_ID_LEN} characters")
    finished = obj.get("finished", {})
    if not isinstance(finished, dict) or len(finished) > MAX_MISSION_TASKS:
        raise WireError(f"finished: must be an object of at most {MAX_MISSION_TASKS} task ids")
    if not all(isinstance(v, str) and 0 < len(v) <= MAX_ID_LEN for kv in finished.items() for v in kv):
        raise WireError(f"finished: task and agent ids must be strings of 1..{MAX_ID_LEN} characters")
    at = obj.get("at")
    plan = Plan(
        at=None if at is None else _position(at, "at"),
        energy=_energy(obj.get("energy")),
        finished=finished,
        done=tuple(done),
        banked=_number(obj.get("banked", 0.0), "banked"),
        agent=_str(obj, "agent"),
        mission=_str(obj, "mission"),
        revision=rev,
        agreed=agreed,
        hold=hold,
        digest=_str(obj, "digest"),
        tasks=tuple(_task(t, j) for j, t in enumerate(tasks)),
    )
    if agent is not None and plan.agent != agent:
        raise WireError(f"agent: '{plan.agent}' does not match the key's agent '{agent}'")
    if len({t.id for t in plan.tasks}) != len(plan.tasks):
        raise WireError("tasks: an id appears twice")
    return plan


# ----------------------------------------------------------------------------- progress

#: A robot's progress message is a few hundred bytes; a larger one is refused unread.
MAX_PROGRESS_BYTES = 2048
PROGRESS_EVENTS = ("started", "done", "failed", "report")


@dataclass(frozen=True, kw_only=True)
class Progress:
    """Robot ``agent``'s progress in ``mission``: ``started``, ``done`` or ``failed`` (``reason``) on
    ``task``, or ``report``: its ``position`` and the ``energy`` it has left (None: its budget in
    the mission), with no task."""

    agent: str
    mission: str
    event: str
    task: str = ""
    reason: str = ""
    position: tuple[float, ...] = ()
    energy: float | None = None


def encode_progress(p: Progress) -> bytes:
    """The wire form of a progress message (compact UTF-8 JSON, docs/protocol.md, "progress")."""
    obj: dict[str, Any] = {"v": SCHEMA_VERSION, "kind": "progress", "agent": p.agent, "mission": p.mission}
    obj["event"] = p.event
    if p.event == "report":
        obj.update({"position": list(p.position), "energy": p.energy})
    else:
        obj.update({"task": p.task, "reason": p.reason[:MAX_ID_LEN]})
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def decode_progress(data: bytes, *, agent: str) -> Progress:
    """Validate and decode a progress message put on agent ``agent``'s key (another agent's is refused)."""
    obj = _json_message(data, "progress", MAX_PROGRESS_BYTES, "a progress message")
    if obj.get("event") not in PROGRESS_EVENTS:
        raise WireError(f"event: must be one of {', '.join(PROGRESS_EVENTS)}")
    reason = obj.get("reason", "")
    if not isinstance(reason, str) or len(reason) > MAX_ID_LEN:
        raise WireError(f"reason: must be a string of at most {MAX_ID_LEN} characters")
    p = Progress(agent=_str(obj, "agent"), mission=_str(obj, "mission"), event=obj["event"])
    if p.agent != agent:
        raise WireError(f"agent: '{p.agent}' does not match the key's agent '{agent}'")
    if p.event == "report":
        return replace(p, position=_position(obj.get("position"), "position"), energy=_energy(obj.get("energy")))
    return replace(p, task=_str(obj, "task"), reason=reason)
