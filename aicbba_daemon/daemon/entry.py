"""Lean process entry of one agent: ``python -m aicbba_daemon.daemon.entry --id ID ...``.

The same flags as ``aicbba agent`` (zenoh's ``-m -e -l -c --no-multicast-scouting --cfg``, plus
``--id --swarm --settings``, the fault overrides, ``--once``, ``--verbose`` and the robot flags), parsed with
argparse so a spawned agent does not load Typer and Rich: the orchestrator spawns 50 of them on
two cores and each must stay well under 60 MB resident. Both parsers end in :func:`run_agent`.

``--exit-with-parent PID`` (given by ``swarm run`` to the agents it spawns, not by hand) makes the
agent die with its orchestrator however that dies: Linux's parent-death signal (SIGKILL, which
also ends a SIGSTOPped agent), and a watchdog thread that stops the agent once its parent is no
longer ``PID`` (covering the moment before the signal was armed, and systems without prctl).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import logging
import os
import random
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from .config import AgentConfig, load_agent_settings, merge_agent_config, robot_description

if TYPE_CHECKING:
    from ..core.model import Scenario
    from ..transport.memory import Transport
    from .agent import AgentDaemon

EXIT_BAD_INPUT = 2
PR_SET_PDEATHSIG = 1
WATCHDOG_S = 0.5

#: A daemon waits up to this long (uniformly random) before it asks whether its id is live, so
#: two started at the same instant rarely ask at once (docs/protocol.md, "One daemon per id").
START_JITTER_S = 0.3


def parser() -> argparse.ArgumentParser:
    """The agent's flags (kept identical to ``aicbba_cli.daemon.agent_command``; a test checks)."""
    p = argparse.ArgumentParser(prog="aicbba agent", description="One CBBA agent daemon over Zenoh.")
    p.add_argument("--id")
    p.add_argument("--swarm")
    p.add_argument("-m", "--mode")
    p.add_argument("-e", "--connect", action="append", default=[])
    p.add_argument("-l", "--listen", action="append", default=[])
    p.add_argument("-c", "--config")
    p.add_argument("--no-multicast-scouting", action="store_true")
    p.add_argument("--cfg", action="append", default=[])
    p.add_argument("--settings")
    for name in ("--drop", "--latency-ms", "--jitter-ms", "--duplicate"):
        p.add_argument(name, type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--once", action="store_true")
    p.add_argument("--json", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    p.add_argument("--describe")
    for name in ("--start", "--end"):
        p.add_argument(name)
    for name in ("--energy", "--energy-per-distance"):
        p.add_argument(name, type=float)
    p.add_argument("--capacity", type=int)
    p.add_argument("--capability", action="append", default=[])
    p.add_argument("--exit-with-parent", type=int, metavar="PID", help=argparse.SUPPRESS)
    return p


def exit_with_parent(parent: int) -> None:
    """Die when process ``parent`` (our parent at spawn) dies: the parent-death signal, plus a
    watchdog thread for the window before it was armed and for systems without prctl."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the watchdog alone
        pass
    if os.getppid() != parent:
        os._exit(1)

    def watchdog() -> None:
        while os.getppid() == parent:
            threading.Event().wait(WATCHDOG_S)
        os._exit(1)  # the orchestrator is gone: nothing will ever stop or read this agent

    threading.Thread(target=watchdog, name="exit-with-parent", daemon=True).start()


def flags_dict(ns: Any) -> dict[str, Any]:
    """Parsed flags as the nested dict :func:`merge_agent_config` takes (None = not given)."""
    zenoh = {
        "mode": ns.mode,
        "connect": tuple(ns.connect or ()),
        "listen": tuple(ns.listen or ()),
        "config": str(ns.config) if ns.config else None,
        "no_multicast_scouting": ns.no_multicast_scouting or None,
        "cfg": tuple(ns.cfg or ()),
    }
    faults = {
        "drop": ns.drop,
        "latency_ms": ns.latency_ms,
        "jitter_ms": ns.jitter_ms,
        "duplicate": ns.duplicate,
        "seed": ns.seed,
    }
    return {
        "id": ns.id,
        "swarm": ns.swarm,
        "once": ns.once or None,
        "verbose": ns.verbose or None,
        "faults": faults,
        "zenoh": zenoh,
        "describe": robot_description(
            ns.describe, ns.start, ns.end, ns.energy, ns.energy_per_distance, ns.capacity, ns.capability
        ),
    }


def build_config(ns: Any) -> AgentConfig:
    """The validated config from parsed flags and the optional settings file (ValueError if bad)."""
    file_settings = load_agent_settings(ns.settings) if ns.settings else {}
    return merge_agent_config(file_settings, flags_dict(ns))


def own_plan(agent: str, scn: Any, mission: str, result: dict[str, Any]) -> dict[str, Any]:
    """What the robot of ``agent`` is to do under a final assignment: its tasks in order, with
    their positions and rewards, and whether the verdict trusts the assignment."""
    verdict = result.get("verdict") or {}
    tasks = [
        {
            "id": t,
            "position": list(scn.tasks[scn.task_index[t]].position),
            "reward": scn.tasks[scn.task_index[t]].reward,
        }
        for t in result["assignment"].get(agent, [])
        if t in scn.task_index
    ]
    return {
        "agent": agent,
        "mission": mission,
        "revision": verdict.get("revision", 0),
        "ok": bool(verdict.get("ok", False)),
        "exit_code": verdict.get("exit_code"),
        "tasks": tasks,
    }


def plan_printer(agent: str, as_json: bool) -> Callable[[Any, str, dict[str, Any]], None]:
    """Print this agent's own path (stdout, one line) each time a final assignment arrives."""

    def show(scn: Any, mission: str, result: dict[str, Any]) -> None:
        plan = own_plan(agent, scn, mission, result)
        if as_json:
            print(json.dumps(plan), flush=True)
            return
        path = " -> ".join(f"{t['id']} ({', '.join(f'{c:g}' for c in t['position'])})" for t in plan["tasks"])
        trust = "ok" if plan["ok"] else f"not ok, exit {plan['exit_code']}"
        print(f"{agent}: mission {mission} revision {plan['revision']} ({trust}): {path or 'no tasks'}", flush=True)

    return show


def serve(
    config: AgentConfig,
    transport: Transport,
    stop: threading.Event | None = None,
    on_final: Callable[[Scenario, str, dict[str, Any]], None] | None = None,
) -> AgentDaemon:
    """Run one daemon on ``transport`` until ``stop`` is set (or its ``once`` mission ends); closes it;
    ``on_final`` sees each final assignment."""
    from . import malloc
    from .agent import AgentDaemon

    malloc.tune()
    daemon = AgentDaemon(config, transport)
    daemon.on_final = on_final
    try:
        daemon.start()
        daemon.run(stop)
    finally:
        transport.close()
    if daemon.twin is not None:
        raise daemon.twin
    return daemon


def run_agent(conf: AgentConfig, json_out: bool = False) -> int:
    """Open the session and run the daemon until SIGTERM/SIGINT (or ``--once``); the exit code.
    Each final assignment prints this agent's own path on stdout (a JSON line with ``json_out``)."""
    from ..algorithms import route
    from ..transport.zenoh_transport import ZenohTransport
    from .agent import DuplicateId

    logging.basicConfig(
        level=logging.INFO if conf.verbose else logging.WARNING,
        stream=sys.stderr,
        format="%(asctime)s %(name)s[" + conf.id + "]: %(message)s",
    )
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        transport = ZenohTransport.open(conf.zenoh, default_mode="client")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ConnectionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    route.warm()  # the phase's route tables, built before any mission rather than in its first round
    time.sleep(random.uniform(0.0, START_JITTER_S))  # two started at once ask for the id at different times
    try:
        serve(conf, transport, stop, on_final=plan_printer(conf.id, json_out))
    except DuplicateId as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, run the agent; bad input is one line on stderr and exit code 2."""
    ns = parser().parse_args(argv)
    if ns.exit_with_parent is not None:
        exit_with_parent(ns.exit_with_parent)
    try:
        conf = build_config(ns)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return run_agent(conf, ns.json)


if __name__ == "__main__":
    sys.exit(main())
