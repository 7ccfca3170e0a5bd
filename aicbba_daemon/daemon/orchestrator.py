"""``swarm run``: router, agent processes, mission, convergence, assignment, clean shutdown.

The orchestrator embeds a router on a free loopback port (or joins ``--connect`` routers), spawns
one OS process per agent, waits until all are alive, publishes the mission (and serves it to late
joiners), applies the kill/restart schedule, detects global convergence with a
:class:`~.monitor.SwarmMonitor`, publishes the final assignment and stops every process it
started: on success, on timeout and on Ctrl-C.
"""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..core.model import Scenario
from ..transport.keys import SwarmKeys, check_chunk
from ..transport.topology import adjacency
from ..transport.wire import Mission, encode_assignment, encode_mission
from ..transport.zenoh_transport import ZenohOptions, ZenohTransport
from .config import SwarmOptions
from .monitor import Snapshot, SwarmMonitor
from .report import collect_result
from .router import loopback_router

ROOT = Path(__file__).resolve().parents[2]
POLL_S = 0.005


class AgentProcesses:
    """The agent processes of one run, each ``python -m aicbba_daemon.daemon.entry --id ID ...``; all reaped."""

    def __init__(self, endpoint: str, swarm: str, *, verbose: bool = False) -> None:
        self.endpoint, self.swarm, self.verbose = endpoint, swarm, verbose
        self.procs: dict[str, subprocess.Popen] = {}
        self.logdir = tempfile.TemporaryDirectory(prefix="aicbba-swarm-")
        self.env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}

    def command(self, aid: str) -> list[str]:
        cmd = [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", aid, "--swarm", self.swarm,
               "-m", "client", "-e", self.endpoint, "--no-multicast-scouting"]
        return cmd + (["--verbose"] if self.verbose else [])

    def spawn(self, aid: str) -> subprocess.Popen:
        """Start (or restart) agent ``aid``; its stderr goes to a log file (or ours when verbose)."""
        check_chunk(aid, "agents.id")
        err = None if self.verbose else open(Path(self.logdir.name) / f"{aid}.log", "ab")
        try:
            proc = subprocess.Popen(self.command(aid), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=err, env=self.env, cwd=str(ROOT))
        finally:
            if err is not None:
                err.close()
        self.procs[aid] = proc
        return proc

    def kill(self, aid: str) -> None:
        """SIGKILL agent ``aid`` and reap it."""
        proc = self.procs.get(aid)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)

    def signal(self, aid: str, sig: int) -> None:
        """Send ``sig`` to agent ``aid`` if it runs."""
        proc = self.procs.get(aid)
        if proc is not None and proc.poll() is None:
            proc.send_signal(sig)

    def log_tail(self, aid: str, lines: int = 3) -> str:
        path = Path(self.logdir.name) / f"{aid}.log"
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:]) if path.exists() else ""

    def stop_all(self, grace_s: float = 5.0) -> None:
        """SIGTERM every process (SIGCONT first: a stopped one could not act on it), wait up to
        ``grace_s``, SIGKILL the rest; reap them all."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        self.logdir.cleanup()


def make_mission(scn: Scenario, opts: SwarmOptions) -> Mission:
    """The mission of ``scn`` under ``opts``, with the topology as neighbour lists."""
    adj = adjacency(opts.topology, scn.n_agents, scn.problem.start)
    fault = {**opts.fault, "neighbors": [sorted(int(j) for j in row.nonzero()[0]) for row in adj]}
    mission_id = f"{scn.name[:40]}-{secrets.token_hex(4)}"
    heuristic = "auto" if opts.algorithm == "ai-cbba" else opts.heuristic
    settle, period, dead = opts.timing(scn.n_agents)
    return Mission(mission_id, scn.to_json(), opts.algorithm, heuristic, opts.seed, fault,
                   settle_ms=settle, period_ms=period, dead_ms=dead)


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


def watch(monitor: SwarmMonitor, procs: AgentProcesses | None, run: RunState, opts: SwarmOptions,
          on_tick: Callable[[RunState], None] | None = None) -> bool:
    """Apply the kill/restart schedule until the swarm converges or the timeout passes."""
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
        if snap.converged and not schedule and not run.awaiting:
            return True
        if now - run.t_publish > opts.timeout_s:
            return False
        time.sleep(POLL_S)


def _apply(what: str, aid: str, monitor: SwarmMonitor, procs: AgentProcesses | None, run: RunState,
           now: float) -> None:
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


def _predictions(scn: Scenario) -> dict[str, float]:
    """The learned selector's predicted score per heuristic, as every agent will compute it
    (run here first so that a broken model fails the run at once, not in every daemon)."""
    from ..learned import select_heuristic

    try:
        return select_heuristic(scn)[1]
    except Exception as exc:
        raise RuntimeError(f"heuristic: the learned selector failed on this mission ({exc})") from None


class Swarm:
    """A router (or a connection to ``opts.connect``), a monitor and the agent processes of
    ``agent_ids``; reusable for several missions (each agent takes the newest mission)."""

    def __init__(self, agent_ids: tuple[str, ...], opts: SwarmOptions) -> None:
        for a in agent_ids:
            check_chunk(a, "agents.id")
        self.agent_ids, self.opts = tuple(agent_ids), opts
        self.keys = SwarmKeys(opts.swarm or f"swarm-{secrets.token_hex(4)}")
        self.transport: ZenohTransport | None = None
        self.procs: AgentProcesses | None = None
        self.payload: bytes | None = None
        self.t_spawn = self.t_alive = 0.0

    def __enter__(self) -> "Swarm":
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        opts = self.opts
        if opts.connect:
            self.transport = ZenohTransport.open(ZenohOptions(mode="client", connect=opts.connect,
                                                              no_multicast_scouting=True))
            endpoint = opts.connect[0]
        else:
            self.transport, endpoint = loopback_router()
        self.monitor = SwarmMonitor(self.transport, self.keys, self.agent_ids)
        self.transport.serve(self.keys.mission, lambda: self.payload)
        self.t_spawn = time.monotonic()
        if opts.spawn:
            self.procs = AgentProcesses(endpoint, self.keys.swarm, verbose=opts.verbose)
            for aid in self.agent_ids:
                self.procs.spawn(aid)
        wait_alive(self.monitor, set(self.agent_ids), opts.startup_timeout_s, self.procs)
        self.t_alive = time.monotonic()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Stop every process this swarm started and close the session (idempotent)."""
        if self.procs is not None:
            self.procs.stop_all()
            self.procs = None
        if self.transport is not None:
            self.transport.close()

    def run(self, scn: Scenario, opts: SwarmOptions | None = None,
            on_tick: Callable[[RunState], None] | None = None) -> tuple[dict[str, Any], int]:
        """Publish a mission of ``scn`` and watch it: the result document and the exit code (0, 1, 130)."""
        opts = opts or self.opts
        missing = set(scn.agent_ids) - set(self.agent_ids)
        if missing:
            raise ValueError(f"agents: the swarm has no agent {sorted(missing)[0]}")
        for _, _, aid in opts.schedule:
            if aid not in scn.agent_index:
                raise ValueError(f"kill: unknown agent '{aid}'")
        assert self.transport is not None
        predictions = _predictions(scn) if opts.algorithm == "ai-cbba" else None
        mission = make_mission(scn, opts)
        self.payload = encode_mission(mission)
        self.monitor.begin(scn, mission)
        run = RunState(t_spawn=self.t_spawn, t_alive=self.t_alive, t_publish=time.monotonic())
        self.transport.put(self.keys.mission, self.payload)
        try:
            converged = watch(self.monitor, self.procs, run, opts, on_tick)
        except KeyboardInterrupt:
            converged, run.interrupted = False, True
        result = collect_result(scn, opts, self.monitor, run, converged, time.monotonic())
        if predictions is not None:
            result["predictions"] = predictions
        if not converged and self.procs is not None:
            for aid, row in result["metrics"]["per_agent"].items():
                if not row.get("reported"):
                    row["log"] = self.procs.log_tail(aid, 2)
        self.transport.put(self.keys.assignment, encode_assignment(mission.mission_id, result))
        return result, 0 if converged else (130 if run.interrupted else 1)


def run_swarm(scn: Scenario, opts: SwarmOptions,
              on_tick: Callable[[RunState], None] | None = None) -> tuple[dict[str, Any], int]:
    """One swarm run of ``scn`` (start, one mission, stop): the result and the exit code (0, 1, 130)."""
    for _, _, aid in opts.schedule:
        if aid not in scn.agent_index:
            raise ValueError(f"kill: unknown agent '{aid}'")
    with Swarm(scn.agent_ids, opts) as swarm:
        return swarm.run(scn, opts, on_tick)
