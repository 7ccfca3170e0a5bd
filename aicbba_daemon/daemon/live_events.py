"""A live run's schedule (``swarm run --events FILE``, docs/live.md, "Live runs"): TOML, one
``[[event]]`` table per event, each with ``at_s`` (seconds after the swarm's first agreed result)
and exactly one action:

==========================================================  =========================================
action                                                      what the orchestrator does
==========================================================  =========================================
``add = [{id = "n1", position = [10, 20], reward = 30}]``   a child mission with the tasks (``replan``)
``cancel = ["t3", "t7"]``                                   a child mission without them (``replan``)
``started = {agent = "a1", task = "t5"}`` (``done``,        the robot's progress on ``progress/a1``
``failed`` with an optional ``reason``)
``report = {agent = "a1", position = [3, 4], energy = 90}`` the robot's report (``energy`` optional)
``join = {id = "r9", start = [50, 50], energy = 300}``      a new agent with that description
``leave = "a2"``                                            the agent's daemon stops (SIGTERM)
``kill = "a2"``                                             the agent's process is SIGKILLed
``restart = "a2"``                                          a stopped or killed agent starts again
``partition = "a0,a1|a2,a3"`` (or lists of ids)             a child mission whose agents hear only
                                                            their own side (``fault.schedule``)
``heal = true``                                             a child mission without the partition
==========================================================  =========================================

Every problem raises ``ValueError("event[i].<field>: <problem>")`` before the swarm starts.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..transport.missions import check_replan
from .faultplan import parse_groups

ACTIONS = (
    "add",
    "cancel",
    "started",
    "done",
    "failed",
    "report",
    "join",
    "leave",
    "kill",
    "restart",
    "partition",
    "heal",
)
#: At most this many events in one schedule.
MAX_EVENTS = 1000


@dataclass(frozen=True)
class LiveEvent:
    """One scheduled event: ``kind`` (one of :data:`ACTIONS`) at ``at_s``, its ``args``."""

    at_s: float
    kind: str
    args: Any
    replan: str = "keep"
    index: int = 0


def _agent_task(raw: Any, where: str, reason: bool) -> dict[str, str]:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a table {{agent = ..., task = ...}}")
    out = {}
    for key in ("agent", "task"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise ValueError(f"{where}.{key}: missing (a string)")
        out[key] = raw[key]
    if reason and "reason" in raw:
        if not isinstance(raw["reason"], str):
            raise ValueError(f"{where}.reason: must be a string")
        out["reason"] = raw["reason"]
    extra = set(raw) - {"agent", "task", "reason"}
    if extra:
        raise ValueError(f"{where}.{sorted(extra)[0]}: unknown field")
    return out


def _report(raw: Any, where: str) -> dict[str, Any]:
    if not isinstance(raw, dict) or not isinstance(raw.get("agent"), str):
        raise ValueError(f"{where}.agent: missing (a string)")
    pos = raw.get("position")
    if not isinstance(pos, list) or not 1 <= len(pos) <= 3 or not all(_finite(x) for x in pos):
        raise ValueError(f"{where}.position: must be 1..3 finite numbers")
    energy = raw.get("energy")
    if energy is not None and not (_finite(energy) and energy >= 0):
        raise ValueError(f"{where}.energy: must be a number >= 0")
    extra = set(raw) - {"agent", "position", "energy"}
    if extra:
        raise ValueError(f"{where}.{sorted(extra)[0]}: unknown field")
    return {"agent": raw["agent"], "position": [float(x) for x in pos], "energy": energy}


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _args(kind: str, raw: Any, where: str) -> Any:
    if kind == "add":
        if isinstance(raw, dict):
            raw = [raw]
        if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
            raise ValueError(f"{where}: must be a task table or a list of them")
        return [dict(t) for t in raw]
    if kind == "cancel":
        if isinstance(raw, str):
            raw = [raw]
        if not isinstance(raw, list) or not raw or not all(isinstance(t, str) and t for t in raw):
            raise ValueError(f"{where}: must be a task id or a list of them")
        return list(raw)
    if kind in ("started", "done", "failed"):
        return _agent_task(raw, where, kind == "failed")
    if kind == "report":
        return _report(raw, where)
    if kind == "partition":
        return parse_groups(raw, where)
    if kind == "heal":
        if raw is not True:
            raise ValueError(f"{where}: must be true")
        return True
    if kind == "join":
        if not isinstance(raw, dict) or not isinstance(raw.get("id"), str) or "start" not in raw:
            raise ValueError(f"{where}: must be an agent table with an id and a start")
        return dict(raw)
    if not isinstance(raw, str) or not raw:  # leave, kill, restart
        raise ValueError(f"{where}: must be an agent id")
    return raw


def parse_events(doc: dict[str, Any]) -> tuple[LiveEvent, ...]:
    """The events of a parsed schedule, sorted by time (stable)."""
    unknown = set(doc) - {"event"}
    if unknown:
        raise ValueError(f"{sorted(unknown)[0]}: unknown table (the schedule holds [[event]] tables)")
    raw = doc.get("event", [])
    if not isinstance(raw, list) or not raw:
        raise ValueError("event: no [[event]] table")
    if len(raw) > MAX_EVENTS:
        raise ValueError(f"event: more than {MAX_EVENTS} events")
    out = []
    for i, ev in enumerate(raw):
        where = f"event[{i}]"
        if not isinstance(ev, dict):
            raise ValueError(f"{where}: must be a table")
        at: Any = ev.get("at_s")
        if not _finite(at) or not 0 <= at <= 86_400:
            raise ValueError(f"{where}.at_s: must be a number of seconds in 0..86400")
        kinds = [k for k in ACTIONS if k in ev]
        if len(kinds) != 1:
            raise ValueError(f"{where}: needs exactly one of {', '.join(ACTIONS)}")
        extra = set(ev) - {"at_s", "replan", *ACTIONS}
        if extra:
            raise ValueError(f"{where}.{sorted(extra)[0]}: unknown field")
        kind = kinds[0]
        replan = ev.get("replan", "keep")
        if "replan" in ev and kind not in ("add", "cancel"):
            raise ValueError(f"{where}.replan: only for add and cancel")
        if not isinstance(replan, str):
            raise ValueError(f"{where}.replan: must be a string")
        check_replan(replan, f"{where}.replan")
        out.append(LiveEvent(float(at), kind, _args(kind, ev[kind], f"{where}.{kind}"), replan, i))
    return tuple(sorted(out, key=lambda e: e.at_s))


def load_events(path: str | Path) -> tuple[LiveEvent, ...]:
    """The events of a TOML schedule file (ValueError naming the file or the field)."""
    try:
        doc = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--events: cannot read '{path}' ({exc})") from None
    return parse_events(doc)
