"""Validated settings of the agent daemon and the swarm run; the agent's loadable from TOML.

Every check raises ``ValueError("<field>: <problem>")`` so the CLI can print one line and exit 2.
An agent TOML file (``aicbba agent --settings FILE``) looks like::

    id = "a0"
    swarm = "demo"
    [zenoh]
    mode = "client"
    connect = ["tcp/10.0.0.1:7447"]
    no_multicast_scouting = true
    [faults]            # optional: overrides the mission's fault injection on this receiver
    drop = 0.1
    latency_ms = 20.0
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, published as tomli (a dependency there)
    import tomli as tomllib

from ..core.model import SCENARIO_VERSION
from ..core.validate import scenario_from_dict
from ..transport.keys import check_chunk
from ..transport.zenoh_transport import ZenohOptions
from .checks import check_nonneg, check_positive, check_probability
from .faultplan import FaultPlan, ProcessEvent, check_order

FAULT_KEYS = ("drop", "latency_ms", "jitter_ms", "duplicate", "seed")


def check_faults(faults: Mapping[str, Any], where: str = "faults") -> dict[str, Any]:
    """A validated fault dict (keys of :data:`FAULT_KEYS`, plus ``topology``, ``neighbors``,
    ``schedule`` and ``clock_skew_ms``, whose contents the agent checks as it applies them)."""
    out: dict[str, Any] = {}
    for key, value in faults.items():
        name = f"{where}.{key}"
        if key in ("drop", "duplicate"):
            out[key] = check_probability(value, name)
        elif key in ("latency_ms", "jitter_ms"):
            out[key] = check_nonneg(value, name)
        elif key == "seed":
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"{name}: must be an integer >= 0 (got {value!r})")
            out[key] = value
        elif key in ("topology", "neighbors", "schedule", "clock_skew_ms"):  # checked where they are applied
            out[key] = value
        else:
            raise ValueError(f"{name}: unknown setting (known: {', '.join(FAULT_KEYS)})")
    return out


@dataclass(frozen=True)
class AgentConfig:
    """One agent daemon: its id (a scenario agent id), the swarm prefix, zenoh options, overrides.

    ``faults`` overrides the mission's fault injection on this receiver (for a daemon on a lossy
    host, say); ``once`` makes the daemon exit after the first final assignment it receives.
    """

    id: str
    swarm: str = "default"
    zenoh: ZenohOptions = field(default_factory=ZenohOptions)
    faults: dict[str, Any] = field(default_factory=dict)
    once: bool = False
    verbose: bool = False
    describe: dict[str, Any] | None = None  # its robot, to join a live mission it is not in

    def __post_init__(self) -> None:
        check_chunk(self.id, "id")
        check_chunk(self.swarm, "swarm")
        object.__setattr__(self, "faults", check_faults(self.faults))
        if self.describe is not None:
            object.__setattr__(self, "describe", check_description(self.describe, self.id))


def check_description(raw: Any, agent: str) -> dict[str, Any]:
    """A robot's own description (the scenario's agent format) for agent ``agent``: its ``id``
    filled in or matching, checked as one agent of a scenario; ValueError naming ``describe.<field>``."""
    if not isinstance(raw, dict):
        raise ValueError("describe: must be an agent object (the scenario's agent format)")
    if raw.get("id", agent) != agent:
        raise ValueError(f"describe.id: '{raw.get('id')}' is not this agent's id '{agent}'")
    desc = {**raw, "id": agent}
    try:
        scenario_from_dict({"version": SCENARIO_VERSION, "agents": [desc], "tasks": []})
    except ValueError as exc:
        raise ValueError(re.sub(r"^agents\[0\]", "describe", str(exc))) from None
    return desc


def _point(spec: str, flag: str) -> list[float]:
    try:
        out = [float(x) for x in spec.split(",")]
    except ValueError:
        out = []
    if not 1 <= len(out) <= 3:
        raise ValueError(f"{flag}: expected X,Y or X,Y,Z (got '{spec}')")
    return out


def robot_description(
    describe: str | Path | None,
    start: str | None = None,
    end: str | None = None,
    energy: float | None = None,
    energy_per_distance: float | None = None,
    capacity: int | None = None,
    capabilities: Sequence[str] | None = None,
) -> dict[str, Any] | None:
    """An agent's robot from ``--describe FILE`` (one JSON agent object) and the robot flags,
    which override the file's fields (None when neither was given); ValueError naming the flag
    or the file. Its fields are checked with the config (:func:`check_description`)."""
    desc: dict[str, Any] = {}
    if describe is not None:
        try:
            desc = json.loads(Path(describe).read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"--describe: cannot read '{describe}' as JSON ({exc})") from None
        if not isinstance(desc, dict):
            raise ValueError(f"--describe: '{describe}' must hold one agent object")
    flags = {
        "start": None if start is None else _point(start, "--start"),
        "end": None if end is None else _point(end, "--end"),
        "energy": energy,
        "energy_per_distance": energy_per_distance,
        "capacity": capacity,
        "capabilities": list(capabilities) if capabilities else None,
    }
    desc.update({k: v for k, v in flags.items() if v is not None})
    if desc and "start" not in desc:
        raise ValueError("--start: a robot's description needs its start (or --describe FILE with one)")
    return desc or None


def _zenoh_from(raw: Mapping[str, Any]) -> dict[str, Any]:
    known = {f.name for f in fields(ZenohOptions)}
    for key in raw:
        if key not in known:
            raise ValueError(f"zenoh.{key}: unknown setting (known: {', '.join(sorted(known))})")
    out = dict(raw)
    for key in ("connect", "listen", "cfg"):
        if key in out:
            if not isinstance(out[key], list) or not all(isinstance(v, str) for v in out[key]):
                raise ValueError(f"zenoh.{key}: must be a list of strings")
            out[key] = tuple(out[key])
    return out


def load_agent_settings(path: str | Path) -> dict[str, Any]:
    """The raw settings of an agent TOML file, checked for unknown keys (flags then override them)."""
    try:
        raw = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"settings: cannot read '{path}' ({exc})") from None
    known = ("id", "swarm", "zenoh", "faults", "once", "verbose", "describe")
    for key in raw:
        if key not in known:
            raise ValueError(f"settings.{key}: unknown setting (known: {', '.join(known)})")
    for key, kind, what in (
        ("id", str, "a string"),
        ("swarm", str, "a string"),
        ("once", bool, "true or false"),
        ("verbose", bool, "true or false"),
    ):
        if key in raw and not isinstance(raw[key], kind):
            raise ValueError(f"settings.{key}: must be {what} (got {raw[key]!r})")
    for key in ("zenoh", "faults", "describe"):
        if key in raw and not isinstance(raw[key], dict):
            raise ValueError(f"settings.{key}: must be a table ([{key}])")
    if "zenoh" in raw:
        raw["zenoh"] = _zenoh_from(raw["zenoh"])
    return raw


def merge_agent_config(file_settings: Mapping[str, Any], flags: Mapping[str, Any]) -> AgentConfig:
    """File settings overridden by the flags that were given (``None`` = not given)."""
    z = {**file_settings.get("zenoh", {}), **{k: v for k, v in flags.get("zenoh", {}).items() if v not in (None, ())}}
    faults = {**file_settings.get("faults", {}), **{k: v for k, v in flags.get("faults", {}).items() if v is not None}}
    top = {k: v for k, v in file_settings.items() if k not in ("zenoh", "faults")}
    top.update({k: v for k, v in flags.items() if k not in ("zenoh", "faults", "describe") and v is not None})
    if flags.get("describe"):
        top["describe"] = {**file_settings.get("describe", {}), **flags["describe"]}
    if not top.get("id"):
        raise ValueError("id: missing (give --id or set id in the settings file)")
    return AgentConfig(zenoh=ZenohOptions(**z), faults=faults, **top)


ALGORITHMS = ("cbba", "ai-cbba")
HEURISTIC_CHOICES = ("H1", "H2", "H3", "H4", "auto")


def parse_event(spec: str, field: str) -> tuple[str, float]:
    """``ID@SECONDS`` (seconds after the mission is published) as ``(id, seconds)``."""
    aid, sep, when = spec.rpartition("@")
    try:
        t = float(when)
    except ValueError:
        t = -1.0
    if not sep or not aid or not (math.isfinite(t) and t >= 0):
        raise ValueError(f"{field}: expected ID@SECONDS with SECONDS >= 0 (got '{spec}')")
    return aid, t


@dataclass(frozen=True)
class SwarmOptions:
    """Settings of one ``swarm run``. Times: ``timeout_s`` from the mission's publication;
    ``settle_ms`` (quiet period), ``period_ms`` (rebroadcast and heartbeat) and ``dead_ms``
    (heartbeat timeout) travel in the mission so every agent uses the same, as do the
    partitions, heals, network changes and clock skews of ``faults`` (see :mod:`.faultplan`). ``zenoh``: the
    orchestrator's own session (zenoh's flags; None = an embedded loopback router, or a client
    of ``connect``). ``linger_s``: how long to keep watching after a result that names silent
    agents, or departed ones the schedule did not kill, publishing superseding revisions
    (default: two heartbeat timeouts, ``2 * dead_ms``; no watching when there are none)."""

    algorithm: str = "cbba"
    heuristic: str = "H1"
    seed: int = 0
    drop: float = 0.0
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0
    topology: str = "full"
    timeout_s: float = 60.0
    startup_timeout_s: float = 30.0
    settle_ms: float | None = None
    period_ms: float | None = None
    dead_ms: float | None = None
    faults: FaultPlan = FaultPlan()
    swarm: str | None = None
    connect: tuple[str, ...] = ()
    zenoh: ZenohOptions | None = None
    spawn: bool = True
    linger_s: float | None = None
    progress: bool = True
    verbose: bool = False
    events: tuple[Any, ...] = ()  # a live run's schedule (``live_events.LiveEvent``), after the first result
    drive_speed: float | None = None  # robots drive along their plans at this speed (units/s)
    improve: bool = False  # the agents run the improvement phase once they agree (the CLI's default: on)

    def __post_init__(self) -> None:
        if self.drive_speed is not None:
            check_positive(self.drive_speed, "drive")
        if any(e.kind in ("join", "leave") for e in self.events) and not self.spawn:
            raise ValueError("events: join and leave start and stop agents: only in a run that spawns them")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm: unknown '{self.algorithm}' (choose from {', '.join(ALGORITHMS)})")
        if self.heuristic not in HEURISTIC_CHOICES:
            raise ValueError(f"heuristic: unknown '{self.heuristic}' (choose from {', '.join(HEURISTIC_CHOICES)})")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: must be an integer >= 0 (got {self.seed!r})")
        check_probability(self.drop, "drop")
        check_probability(self.duplicate, "duplicate")
        for name in ("latency_ms", "jitter_ms"):
            check_nonneg(getattr(self, name), name)
        for name in ("timeout_s", "startup_timeout_s", "settle_ms", "period_ms", "dead_ms"):
            if getattr(self, name) is not None:
                check_positive(getattr(self, name), name)
        from ..transport.topology import parse_topology

        parse_topology(self.topology)
        if self.swarm is not None:
            check_chunk(self.swarm, "swarm")
        if (
            not self.spawn
            and not self.connect
            and not (
                self.zenoh is not None
                and (self.zenoh.connect or self.zenoh.listen or self.zenoh.config or self.zenoh.cfg)
            )
        ):
            raise ValueError(
                "no-spawn: the agents run elsewhere: give their router, -e/--connect ENDPOINT or -c/--config FILE"
            )
        if self.schedule and not self.spawn:
            raise ValueError("kill: only agents this run spawned can be killed, restarted, hung or resumed")
        if self.spawn and self.zenoh is not None and (self.zenoh.config or self.zenoh.cfg):
            raise ValueError(
                "config: -c/--cfg set the orchestrator's own session (its identity), which spawned "
                "agents must not share: add --no-spawn and start each agent with its own -c"
            )
        if self.linger_s is not None:
            check_nonneg(self.linger_s, "linger")
        check_order(self.faults.process, self.faults.partitions, self.faults.heals)

    @property
    def schedule(self) -> list[ProcessEvent]:
        """The process events in time order, which the orchestrator carries out: ``kill``
        (SIGKILL), ``restart`` (start again), ``hang`` (SIGSTOP), ``resume`` (SIGCONT)."""
        return self.faults.schedule

    def timing(self, n_agents: int) -> tuple[float, float, float]:
        """``(settle_ms, period_ms, dead_ms)``, the unset ones scaled to the swarm size: the period
        is ``max(100, 4 N)`` ms (N agents each hear N-1 rebroadcasts per period), the quiet period
        one period, the heartbeat timeout ``max(1500, 10 periods)``."""
        period = self.period_ms or max(100.0, 4.0 * n_agents)
        settle = self.settle_ms or period
        return settle, period, self.dead_ms or max(1500.0, 10 * period)

    @property
    def fault(self) -> dict[str, Any]:
        """The fault part of the mission (the neighbour lists are added from the scenario)."""
        return {
            "drop": self.drop,
            "latency_ms": self.latency_ms,
            "jitter_ms": self.jitter_ms,
            "duplicate": self.duplicate,
            "seed": self.seed,
            "topology": self.topology,
        }
