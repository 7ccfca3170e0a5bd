"""Watching one mission run: the process schedule applied, agreement awaited, late changes published.

:func:`watch` applies the process schedule (kill, restart, hang, resume) until the swarm agrees
(or agrees per component, or with silent agents, for ``hold_s``: see :func:`final`) with nothing
left to happen; :func:`linger` keeps watching after the result while agents are silent, or
departed without the schedule having killed them (a relay router between them and the rest died,
or they hung past zenoh's lease: they may come back as new incarnations), and publishes a
superseding revision whenever the swarm settles on another agreed state.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..transport.wire import Mission
from .config import SwarmOptions
from .monitor import Snapshot, SwarmMonitor
from .procs import AgentProcesses

#: How often (s) the orchestrator looks at the swarm (a snapshot of 50 agents costs about 1 ms).
POLL_S = 0.02


def faults_settle_by(mission: Mission, opts: SwarmOptions) -> float:
    """Seconds after the mission until every scheduled fault can have shown: a hang or a
    partition is seen only after ``dead_ms`` without heartbeats (plus two periods for the
    survivors' releases to be reported), so an agreement reached before then is not final."""
    silent = [t for t, what, _ in opts.schedule if what == "hang"]
    silent += [e["at_s"] for e in mission.fault.get("schedule", ()) if "partition" in e]
    last_net = max((e["at_s"] for e in mission.fault.get("schedule", ())), default=0.0)
    lag = (mission.dead_ms + 2 * mission.period_ms) / 1000.0
    return max([last_net, *(t + lag for t in silent)])


@dataclass
class RunState:
    """Times (monitor clock) and events of one mission run."""

    t_spawn: float = 0.0
    t_alive: float = 0.0
    t_publish: float = 0.0
    events: list[tuple[float, str, str]] = field(default_factory=list)
    awaiting: dict[str, float] = field(default_factory=dict)  # restarted/resumed agent -> since when
    snapshot: Snapshot | None = None
    interrupted: bool = False
    interrupted_by: str = "SIGINT"
    superseded_by: str | None = None  # the agents run this mission instead of ours
    revision: int = -1  # of the last published assignment (-1: none yet)
    revisions: list[dict[str, Any]] = field(default_factory=list)
    published_key: tuple | None = None
    last_result: dict[str, Any] | None = None
    net_until: float = 0.0  # seconds after the mission until every scheduled fault can have shown
    degraded_since: float | None = None  # when the current partial agreement began
    degraded_key: tuple | None = None


def wait_alive(monitor: SwarmMonitor, ids: set[str], timeout_s: float, procs: AgentProcesses | None) -> None:
    """Block until every id in ``ids`` holds a liveliness token; raise TimeoutError naming the missing."""
    deadline = time.monotonic() + timeout_s
    while not ids <= monitor.alive_ids():
        if procs is not None:
            dead = [a for a in ids if a in procs.procs and procs.procs[a].poll() is not None]
            if dead:
                raise RuntimeError(f"agent {dead[0]} exited at startup: {procs.log_tail(dead[0])}")
        if time.monotonic() > deadline:
            missing = sorted(ids - monitor.alive_ids())
            raise TimeoutError(f"startup: agents not alive after {timeout_s:g} s: {', '.join(missing[:10])}")
        time.sleep(POLL_S)


Publish = Callable[[Snapshot], None]


def final(snap: Snapshot, run: RunState, now: float, hold_s: float) -> bool:
    """Whether ``snap`` may be published: converged, or agreed per component / with silent
    agents continuously for ``hold_s`` (a transient split or a slow release is not a verdict)."""
    if not snap.agreed or snap.state_key != run.degraded_key:
        run.degraded_since, run.degraded_key = None, snap.state_key
    if not snap.agreed:
        return False
    if snap.converged and not snap.silent:
        return True
    if run.degraded_since is None:
        run.degraded_since = now
    return now - run.degraded_since >= hold_s


def watch(
    monitor: SwarmMonitor,
    procs: AgentProcesses | None,
    run: RunState,
    opts: SwarmOptions,
    on_tick: Callable[[RunState], None] | None = None,
    hold_s: float = 1.5,
) -> bool:
    """Apply the process schedule until the swarm agrees (or agrees per component, or with
    silent agents, for ``hold_s``) with nothing left to happen; False at the timeout."""
    schedule = opts.schedule
    while True:
        now = time.monotonic()
        while schedule and now - run.t_publish >= schedule[0][0]:
            _, what, aid = schedule.pop(0)
            _apply(what, aid, monitor, procs, run, now)
        run.awaiting = {a: t for a, t in run.awaiting.items() if not monitor.reported_since(a, t)}
        run.snapshot = snap = monitor.snapshot()
        if on_tick is not None:
            on_tick(run)
        if snap.superseded_by is not None:  # the swarm runs another mission: ours is over
            run.superseded_by = snap.superseded_by
            return False
        pending = bool(schedule) or bool(run.awaiting) or now - run.t_publish < run.net_until
        if final(snap, run, now, hold_s) and not pending:
            return True
        if now - run.t_publish > opts.timeout_s:
            return False
        time.sleep(POLL_S)


def killed(run: RunState, index: Mapping[str, int]) -> frozenset[int]:
    """The agents the schedule killed and did not restart (they do not come back)."""
    out: set[int] = set()
    for _, what, aid in run.events:
        if aid in index and what in ("kill", "restart"):
            (out.add if what == "kill" else out.discard)(index[aid])
    return frozenset(out)


def awaited(snap: Snapshot, gone: frozenset[int]) -> set[int]:
    """The agents that may still change the result: silent ones, and departed ones not in
    ``gone`` (the killed): cut off behind a dead relay router or hung past zenoh's lease, they
    may come back, as new incarnations."""
    return snap.silent | (snap.departed - gone)


def linger(
    monitor: SwarmMonitor,
    run: RunState,
    publish: Publish,
    until: float,
    hold_s: float,
    gone: frozenset[int] = frozenset(),
) -> None:
    """While agents are :func:`awaited` (until ``until``): publish a superseding revision whenever
    the swarm settles on another agreed state; stop once none is awaited and that state is out."""
    while time.monotonic() < until:
        now = time.monotonic()
        run.snapshot = snap = monitor.snapshot()
        if final(snap, run, now, hold_s) and snap.state_key != run.published_key:
            publish(snap)
        if not awaited(snap, gone) and snap.state_key == run.published_key:
            return
        time.sleep(POLL_S * 4)


def _apply(what: str, aid: str, monitor: SwarmMonitor, procs: AgentProcesses | None, run: RunState, now: float) -> None:
    if procs is None or aid not in procs.procs:
        raise ValueError(f"{what}: unknown agent '{aid}'")
    if what in ("hang", "resume"):  # a hung process keeps its token: only heartbeats reveal it
        procs.signal(aid, signal.SIGSTOP if what == "hang" else signal.SIGCONT)
        if what == "resume":
            run.awaiting[aid] = now
    else:
        procs.kill(aid)
        if what == "kill":
            monitor.forget(aid)
        else:
            procs.spawn(aid)
            run.awaiting[aid] = now
    run.events.append((now, what, aid))
