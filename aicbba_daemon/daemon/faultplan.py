"""Fault schedules of a swarm run: process events, partitions, network changes and clock skews.

Flags are shorthands (``--kill a1@1.0``, ``--partition "a0,a1|a2,a3@1.0"``, ``--heal 3.0``,
``--clock-skew a1=+600000``); one TOML file (``--faults FILE``) holds the same over time::

    [[event]]
    at = 1.0
    partition = [["a0", "a1"], ["a2", "a3"]]   # or "a0,a1|a2,a3"
    [[event]]
    at = 3.0
    heal = true
    [[event]]
    at = 0.5
    hang = "a2"                                 # kill, restart, hang, resume: one agent id
    [[event]]
    at = 2.0
    drop = 0.3                                  # any of drop, latency_ms, jitter_ms, duplicate
    latency_ms = 20.0
    [clock_skew]
    a1 = 600000                                 # milliseconds added to a1's wall clock

Process events are carried out by the orchestrator (signals to the agents it spawned); the
network events and the skews travel in the mission (``fault.schedule``, ``fault.clock_skew_ms``)
and each receiving agent applies them on its own clock (docs/protocol.md). Every check raises
``ValueError("<field>: <problem>")``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, published as tomli (a dependency there)
    import tomli as tomllib

from .checks import check_nonneg, check_probability

PROCESS_EVENTS = ("kill", "restart", "hang", "resume")
NET_KEYS = ("drop", "latency_ms", "jitter_ms", "duplicate")
#: Largest clock skew accepted (one day), in milliseconds.
MAX_SKEW_MS = 86_400_000

Groups = tuple[tuple[str, ...], ...]


class ProcessEvent(NamedTuple):
    """``what`` (kill, restart, hang or resume) happens to ``agent`` ``at`` seconds after the mission."""

    at: float
    what: str
    agent: str


class Partition(NamedTuple):
    """From ``at`` seconds on, only agents of one group hear each other (until a heal)."""

    groups: Groups
    at: float


class NetChange(NamedTuple):
    """From ``at`` seconds on, these network settings (``NET_KEYS``) hold, by name."""

    at: float
    settings: tuple[tuple[str, float], ...]


class ClockSkew(NamedTuple):
    """Milliseconds added to ``agent``'s wall clock."""

    agent: str
    ms: float


def _time(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: must be a number of seconds >= 0 (got {value!r})")
    return float(value)


def parse_groups(spec: Any, name: str) -> Groups:
    """``"a0,a1|a2,a3"`` (or a list of lists of ids) as groups of agent ids, none in two groups."""
    if isinstance(spec, str):
        raw = [[a.strip() for a in part.split(",") if a.strip()] for part in spec.split("|")]
    elif isinstance(spec, list) and all(isinstance(g, list) for g in spec):
        raw = spec
    else:
        raise ValueError(f"{name}: expected groups like 'a0,a1|a2,a3' (got {spec!r})")
    groups = tuple(tuple(str(a) for a in g) for g in raw)
    if len(groups) < 2 or any(not g for g in groups):
        raise ValueError(f"{name}: needs at least two non-empty groups separated by '|' (got {spec!r})")
    seen: set[str] = set()
    for g in groups:
        for a in g:
            if not isinstance(a, str) or a in seen:
                raise ValueError(f"{name}: agent '{a}' appears in two groups")
            seen.add(a)
    return groups


def parse_partition(spec: str) -> Partition:
    """``GROUPS@SECONDS`` as a :class:`Partition`."""
    groups, sep, when = spec.rpartition("@")
    if not sep:
        raise ValueError(f"partition: expected 'a0,a1|a2,a3@SECONDS' (got '{spec}')")
    try:
        t = float(when)
    except ValueError:
        raise ValueError(f"partition: expected 'a0,a1|a2,a3@SECONDS' (got '{spec}')") from None
    return Partition(parse_groups(groups, "partition"), _time(t, "partition"))


def parse_skew(spec: str) -> ClockSkew:
    """``ID=+MS`` (or ``ID=-MS``) as a :class:`ClockSkew`."""
    aid, sep, ms = spec.partition("=")
    try:
        value = float(ms)
    except ValueError:
        value = math.nan
    if not sep or not aid or not math.isfinite(value) or abs(value) > MAX_SKEW_MS:
        raise ValueError(f"clock-skew: expected ID=+MS within +-{MAX_SKEW_MS} ms (got '{spec}')")
    return ClockSkew(aid, value)


def _file_skew(aid: str, value: Any) -> ClockSkew:
    """One ``[clock_skew]`` entry of a faults file, its bad value shown as written."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not abs(value) <= MAX_SKEW_MS:
        raise ValueError(f"faults.clock_skew.{aid}: must be milliseconds within +-{MAX_SKEW_MS} (got {value!r})")
    return parse_skew(f"{aid}={value}")


@dataclass(frozen=True)
class FaultPlan:
    """Everything a ``--faults`` file (or the flags) schedules, agents named by id; ``heals``:
    the seconds at which a partition ends."""

    process: tuple[ProcessEvent, ...] = ()
    partitions: tuple[Partition, ...] = ()
    heals: tuple[float, ...] = ()
    net: tuple[NetChange, ...] = ()
    clock_skew: tuple[ClockSkew, ...] = ()

    def __add__(self, other: FaultPlan) -> FaultPlan:
        """Both plans' events (the flags' and a file's), each kind in this order."""
        return FaultPlan(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    @property
    def schedule(self) -> list[ProcessEvent]:
        """The process events in time order (then by kind and agent)."""
        return sorted(self.process)


def _net_event(ev: Mapping[str, Any], name: str) -> tuple[tuple[str, float], ...]:
    out = []
    for key in NET_KEYS:
        if key in ev:
            check = check_probability if key in ("drop", "duplicate") else check_nonneg
            out.append((key, check(ev[key], f"{name}.{key}")))
    return tuple(out)


def _event(ev: Any, name: str, plan: dict[str, list]) -> None:
    if not isinstance(ev, dict):
        raise ValueError(f"{name}: must be a table")
    known = ("at", "partition", "heal", *PROCESS_EVENTS, *NET_KEYS)
    for key in ev:
        if key not in known:
            raise ValueError(f"{name}.{key}: unknown field (known: {', '.join(known)})")
    if "at" not in ev:
        raise ValueError(f"{name}.at: missing (seconds after the mission)")
    t = _time(ev["at"], f"{name}.at")
    kinds = [k for k in ("partition", "heal", *PROCESS_EVENTS) if k in ev] + (["net"] if _net_event(ev, name) else [])
    if len(kinds) != 1:
        raise ValueError(
            f"{name}: needs exactly one of partition, heal, {', '.join(PROCESS_EVENTS)} or "
            f"network settings (got {', '.join(kinds) or 'none'})"
        )
    kind = kinds[0]
    if kind == "partition":
        plan["partitions"].append(Partition(parse_groups(ev["partition"], f"{name}.partition"), t))
    elif kind == "heal":
        if ev["heal"] is not True:
            raise ValueError(f"{name}.heal: must be true")
        plan["heals"].append(t)
    elif kind == "net":
        plan["net"].append(NetChange(t, _net_event(ev, name)))
    else:
        if not isinstance(ev[kind], str) or not ev[kind]:
            raise ValueError(f"{name}.{kind}: must be an agent id")
        plan["process"].append(ProcessEvent(t, kind, ev[kind]))


def load_fault_plan(path: str | Path) -> FaultPlan:
    """The :class:`FaultPlan` of a TOML file (see the module docstring)."""
    try:
        raw = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"faults: cannot read '{path}' ({exc})") from None
    for key in raw:
        if key not in ("event", "clock_skew"):
            raise ValueError(f"faults.{key}: unknown section (known: event, clock_skew)")
    events = raw.get("event", [])
    if not isinstance(events, list):
        raise ValueError("faults.event: must be an array of tables ([[event]])")
    plan: dict[str, list] = {"process": [], "partitions": [], "heals": [], "net": []}
    for n, ev in enumerate(events):
        _event(ev, f"faults.event[{n}]", plan)
    skews = raw.get("clock_skew", {})
    if not isinstance(skews, dict):
        raise ValueError("faults.clock_skew: must be a table of ID = MS")
    skew = tuple(_file_skew(a, v) for a, v in skews.items())
    return FaultPlan(tuple(plan["process"]), tuple(plan["partitions"]), tuple(plan["heals"]), tuple(plan["net"]), skew)


def check_order(process: Sequence[ProcessEvent], partitions: Sequence[Partition], heals: Sequence[float]) -> None:
    """Refuse schedules that cannot happen: a restart before a kill of that agent, a resume
    before a hang, a heal with no partition before it."""
    state: dict[str, str] = {}
    for t, what, aid in sorted(process):
        prev = state.get(aid, "running")
        if what == "restart" and prev != "killed":
            raise ValueError(f"restart: {aid}@{t:g} has no kill of {aid} before it")
        if what == "resume" and prev != "hung":
            raise ValueError(f"resume: {aid}@{t:g} has no hang of {aid} before it")
        if what in ("kill", "hang") and prev == "killed":
            raise ValueError(f"{what}: {aid}@{t:g} comes after {aid} was killed (restart it first)")
        state[aid] = {"kill": "killed", "hang": "hung"}.get(what, "running")
    first = min((t for _, t in partitions), default=None)
    for t in heals:
        if first is None or t <= first:
            raise ValueError(f"heal: {t:g} s has no partition before it")


def mission_schedule(
    agent_index: Mapping[str, int],
    partitions: Sequence[Partition],
    heals: Sequence[float],
    net: Sequence[NetChange],
) -> list[dict]:
    """The ``fault.schedule`` of a mission: events with agent indices, sorted by ``at_s``."""
    events: list[dict[str, Any]] = []
    for groups, t in partitions:
        for g in groups:
            for a in g:
                if a not in agent_index:
                    raise ValueError(f"partition: unknown agent '{a}'")
        events.append({"at_s": t, "partition": [sorted(agent_index[a] for a in g) for g in groups]})
    events += [{"at_s": t, "heal": True} for t in heals]
    events += [{"at_s": t, **dict(kv)} for t, kv in net]
    return sorted(events, key=lambda e: e["at_s"])


def skew_list(agent_ids: Sequence[str], skews: Sequence[ClockSkew]) -> list[int] | None:
    """``fault.clock_skew_ms``: one integer per agent (None when no agent is skewed)."""
    if not skews:
        return None
    index = {a: i for i, a in enumerate(agent_ids)}
    out = [0] * len(agent_ids)
    for aid, ms in skews:
        if aid not in index:
            raise ValueError(f"clock-skew: unknown agent '{aid}'")
        out[index[aid]] = int(round(ms))
    return out


def partition_at(schedule: Sequence[Mapping[str, Any]], t: float) -> list[list[int]] | None:
    """The partition groups in force ``t`` seconds after the mission (None: no partition)."""
    current = None
    for ev in schedule:
        if ev["at_s"] > t:
            break
        if "partition" in ev:
            current = ev["partition"]
        elif ev.get("heal"):
            current = None
    return current


def rebase_schedule(schedule: Sequence[Mapping[str, Any]], elapsed_s: float) -> list[dict[str, Any]]:
    """A mission's ``fault.schedule`` as its child must carry it, ``elapsed_s`` seconds after the
    parent was announced: each agent times a schedule from its own receipt of the mission
    (docs/protocol.md), so the events that already happened are collapsed into what is in force
    now (the network settings reached, the partition not healed since), at ``at_s`` 0, and the
    later ones keep their moment (``at_s`` less ``elapsed_s``). Without this a child would play
    its parent's whole schedule again from its own receipt."""
    net: dict[str, Any] = {}
    split: list[list[int]] | None = None
    later: list[dict[str, Any]] = []
    for ev in schedule:
        if ev["at_s"] > elapsed_s:
            later.append({**ev, "at_s": round(float(ev["at_s"]) - elapsed_s, 6)})
        elif "partition" in ev:
            split = ev["partition"]
        elif ev.get("heal"):
            split = None
        else:
            net.update((k, v) for k, v in ev.items() if k != "at_s")
    now: list[dict[str, Any]] = [{"at_s": 0.0, **net}] if net else []
    now += [{"at_s": 0.0, "partition": split}] if split is not None else []
    return now + later
