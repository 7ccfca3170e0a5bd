"""The agent launcher: import once, fork every agent before any Zenoh session exists.

A fresh Python interpreter and its imports (numpy, zenoh, msgpack, the engine) cost about 0.5 s
of CPU; paid once per agent, ten agents on two cores would take 2-3 s to come alive. The
launcher, ``python -m aicbba_daemon.daemon.launcher --exit-with-parent PID``, imports all of it
once and forks one child per agent on request. A child holds no session of the launcher's (the
launcher never opens one): it opens its own, declares its own liveliness token and runs
:func:`aicbba_daemon.daemon.entry.main` with the agent's flags, so every agent is still a fully
independent process with its own pid. The chain of parent-death signals holds: the launcher dies
with the orchestrator, each agent with the launcher.

Protocol on the pipes (one JSON object per line): the launcher says ``{"ready": pid}``; the
orchestrator asks ``{"argv": [...], "log": path-or-null}``; the launcher answers
``{"started": pid}``, and ``{"exited": pid, "code": n}`` when it reaps a child. End of input: the
launcher waits for its children and exits.
"""

from __future__ import annotations

import json
import os
import sys
import threading
from collections.abc import Sequence
from typing import Any

OUT_LOCK = threading.Lock()


def _say(obj: dict[str, Any]) -> None:
    with OUT_LOCK:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def preload() -> None:
    """Import what every agent needs, and run a tiny mission through the engine and the wire
    (no session), so that forked children start warm: lazily imported modules such as
    ``numpy.random`` (about 50 ms per agent at its first mission, profiled) load once, here."""
    import msgpack  # noqa: F401
    import numpy.random  # noqa: F401
    import zenoh  # noqa: F401

    from ..core.validate import scenario_from_dict
    from ..transport import zenoh_transport  # noqa: F401
    from ..transport.wire import Mission, decode_bid, decode_mission, encode_bid, encode_mission
    from . import agent, entry  # noqa: F401
    from .mission import MissionRun

    raw = {
        "version": 1,
        "name": "warm",
        "agents": [{"id": "w0", "start": [0, 0]}, {"id": "w1", "start": [1, 0]}],
        "tasks": [{"id": "t0", "position": [2, 0], "reward": 5.0}],
    }
    mission = decode_mission(
        encode_mission(
            Mission(mission_id="warm", scenario=raw, algorithm="cbba", heuristic="H1", seed=0, fault={"drop": 0.1})
        )
    )
    run = MissionRun(mission, scenario_from_dict(mission.scenario), 0, "H1", dict(mission.fault), set(), 0.0)
    state, msg = run.engine.step(run.state, [], 1)
    decode_bid(encode_bid(msg, "warm"), mission="warm", n_agents=2, n_tasks=1)


def _child(argv: Sequence[str], log: str | None) -> None:
    """In the forked child: plain signal handlers, its own stdio, then the agent; never returns."""
    import signal

    code = 1
    try:
        for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        devnull = os.open(os.devnull, os.O_RDWR)
        os.dup2(devnull, 0)
        os.dup2(devnull, 1)
        if log is not None:
            err = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            os.dup2(err, 2)
            os.close(err)
        os.close(devnull)
        sys.stdin = open(os.devnull)  # noqa: SIM115 - the child's whole life
        from .entry import main

        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # report, never fall back into the launcher's loop
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stderr.flush()
        finally:
            os._exit(code)


def _reap(children: set[int], lock: threading.Lock, done: threading.Event) -> None:
    """Reap every child as it exits and report its exit code."""
    while True:
        try:
            pid, status = os.waitpid(-1, 0)
        except ChildProcessError:
            if done.is_set():
                return
            done.wait(0.05)
            continue
        with lock:
            children.discard(pid)
        _say({"exited": pid, "code": os.waitstatus_to_exitcode(status)})


def serve(stdin: Any = None) -> int:
    """Fork one agent per request line until end of input, then wait for the children."""
    stdin = stdin or sys.stdin
    children: set[int] = set()
    lock, done = threading.Lock(), threading.Event()
    reaper = threading.Thread(target=_reap, args=(children, lock, done), name="reaper", daemon=True)
    reaper.start()
    _say({"ready": os.getpid()})
    for line in stdin:
        req = json.loads(line)
        with lock:
            pid = os.fork()
            if pid == 0:
                _child([*req["argv"], "--exit-with-parent", str(os.getppid())], req.get("log"))
            children.add(pid)
        _say({"started": pid})
    done.set()
    reaper.join()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``--exit-with-parent PID`` (required): die with the orchestrator; then serve."""
    import argparse

    p = argparse.ArgumentParser(prog="aicbba-launcher")
    p.add_argument("--exit-with-parent", type=int, required=True, metavar="PID")
    p.add_argument("--swarm", default="", help="label only: the swarm this launcher serves")
    ns = p.parse_args(argv)
    from .entry import exit_with_parent

    exit_with_parent(ns.exit_with_parent)
    preload()
    return serve()


if __name__ == "__main__":
    sys.exit(main())
