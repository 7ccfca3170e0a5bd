"""What two fault classes of the campaign set up around a swarm besides its options.

``relay-router``: the orchestrator joins a router of this process (:func:`loopback_router`); a
second router, its own process (``python -m aicbba_daemon.daemon.router``), connects to it, and
the agents of :attr:`Rig.relay` connect only to that relay, so they reach everyone else through
it alone. The relay is SIGKILLed :attr:`Rig.relay_kill_at` seconds after the mission.

``relay-return`` (:mod:`.zombies`) sets the same relay up and leaves its death and return to its
own hook (:attr:`Rig.relay_kill_at` None).

``insider``: agent :attr:`Rig.insider` is run by :mod:`.insider` (the real daemon whose first
bids of each mission carry forged stamps, :attr:`Rig.forgery`) instead of the plain entry.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

from ..daemon.config import SwarmOptions
from ..daemon.procs import AgentProcesses
from ..daemon.router import loopback_router, start_router_process, stop_process
from ..daemon.watch import RunState
from .insider import DELAY_S


@dataclass(frozen=True)
class Rig:
    """The set-up of a class beyond its swarm options (empty for most classes)."""

    relay: tuple[str, ...] = ()
    relay_kill_at: float | None = None
    insider: str | None = None
    forgery: tuple[str, ...] = ()  # the insider's VARIANT COUNT VICTIMS (agent indices, comma-separated)
    zombie: str | None = None  # relay-return or hang-lease (:mod:`.zombies`)
    hung: str | None = None  # hang-lease's victim


@dataclass
class Rigged:
    """A rig in force: the options, the spawn overrides and the tick hook to run the swarm with."""

    opts: SwarmOptions
    via: Mapping[str, str]
    wrap: Mapping[str, Sequence[str]]
    on_tick: Callable[[RunState], None] | None = None
    relay: tuple[subprocess.Popen[str], str, str] | None = None  # the relay, its endpoint, its upstream


def _hook(proc: subprocess.Popen[str] | None, at: float, hold_s: float) -> Callable[[RunState], None]:
    """A tick hook that keeps the watch from taking an agreement as final before ``hold_s``
    seconds after the mission and, with a relay ``proc``, SIGKILLs it ``at`` seconds after the
    mission (an event ``kill relay-router``)."""

    def on_tick(run: RunState) -> None:
        run.net_until = max(run.net_until, hold_s)
        now = time.monotonic()
        if proc is not None and proc.poll() is None and now - run.t_publish >= at:
            proc.kill()
            proc.wait(timeout=5)
            run.events.append((now, "kill", "relay-router"))

    return on_tick


@contextmanager
def rigged(rig: Rig, opts: SwarmOptions, period_s: float) -> Iterator[Rigged]:
    """Set ``rig`` up for a swarm of ``opts`` and tear it down after (every process it started is
    reaped, every session closed). ``period_s``: the mission's period. An agreement is not final
    before two periods after the relay's death (the survivors' releases must be reported), nor
    before the insider's forged bids (one a period from :data:`.insider.DELAY_S`) and two more
    periods (the receivers' counts must be reported)."""
    wrap: dict[str, list[str]] = {}
    if rig.insider is not None:
        wrap[rig.insider] = ["aicbba_daemon.experiments.insider", *rig.forgery]
        hold = DELAY_S + (int(rig.forgery[1]) + 2) * period_s
        yield Rigged(opts, {}, wrap, _hook(None, 0.0, hold))
        return
    if not rig.relay:
        yield Rigged(opts, {}, wrap)
        return
    main, upstream = loopback_router()
    relay: subprocess.Popen[str] | None = None
    try:
        relay, endpoint = start_router_process(opts.swarm or "", connect=(upstream,))
        at = rig.relay_kill_at if rig.relay_kill_at is not None else opts.timeout_s + 1.0  # None: never
        on_tick = _hook(relay, at, at + 2 * period_s)
        via = dict.fromkeys(rig.relay, endpoint)
        yield Rigged(replace(opts, connect=(upstream,)), via, wrap, on_tick, (relay, endpoint, upstream))
    finally:
        if relay is not None:
            stop_process(relay)
        main.close()


def check_rig(rig: Rig, procs: AgentProcesses | None, result: Mapping[str, Any]) -> list[str]:
    """What the rig itself must have done: the relay killed during the run, the agents behind
    it cut off but still running (not crashed), the insider still running."""
    out = []
    running = {a for a, p in (procs.procs.items() if procs is not None else ()) if p.poll() is None}
    if rig.relay:
        events = result.get("metrics", {}).get("events") or []
        if rig.relay_kill_at is not None and not any(e.get("agent") == "relay-router" for e in events):
            out.append("relay router: never killed during the run")
        out += [
            f"relay: {a} behind the relay exited (cut off agents keep running)" for a in rig.relay if a not in running
        ]
    if rig.insider is not None and rig.insider not in running:
        out.append(f"insider: {rig.insider} exited")
    return out
