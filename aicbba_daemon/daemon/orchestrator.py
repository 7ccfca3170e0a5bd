"""``swarm run``: router, agent processes, mission, agreement, verdict, assignment, clean shutdown.

The orchestrator starts a router process on a free loopback port (or joins routers with zenoh's flags),
spawns one OS process per agent (each exits when the orchestrator dies, however it dies), waits
until all are alive, publishes the mission (and serves it to late joiners), applies the process
schedule (kill, restart, hang, resume), watches agreement with a :class:`~.monitor.SwarmMonitor`,
and publishes the assignment derived from the agreed state with its verdict. A state agreed only
per component or with silent agents must hold for ``dead_ms`` before it is published; while
agents stay silent, or departed without being killed, the orchestrator lingers and publishes a
superseding revision when the swarm
agrees again. It stops every process it started: on success, on timeout and on Ctrl-C.
"""

from __future__ import annotations

import secrets
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..core.model import Scenario
from ..core.verdict import exit_code
from ..transport.keys import ROOT, SwarmKeys, check_chunk
from ..transport.topology import adjacency
from ..transport.wire import Mission, encode_assignment, encode_mission
from ..transport.zenoh_transport import ZenohOptions, ZenohTransport
from .config import SwarmOptions
from .faultplan import mission_schedule, skew_list
from .monitor import Snapshot, SwarmMonitor
from .procs import AgentProcesses
from .report import collect_result
from .router import start_router_process, stop_process
from .watch import RunState, awaited, faults_settle_by, killed, linger, wait_alive, watch

#: At most how long (s) a result waits for the statuses it asks for (or three periods, if longer).
REFRESH_S = 0.5


def make_mission(scn: Scenario, opts: SwarmOptions) -> Mission:
    """The mission of ``scn`` under ``opts``: the topology as neighbour lists, the network
    schedule (partitions, heals, drop and latency changes) and the clock skews."""
    adj = adjacency(opts.topology, scn.n_agents, scn.problem.start)
    fault = {**opts.fault, "neighbors": [sorted(int(j) for j in row.nonzero()[0]) for row in adj]}
    schedule = mission_schedule(scn.agent_index, opts.faults.partitions, opts.faults.heals, opts.faults.net)
    if schedule:
        fault["schedule"] = schedule
    skew = skew_list(scn.agent_ids, opts.faults.clock_skew)
    if skew is not None:
        fault["clock_skew_ms"] = skew
    heuristic = "auto" if opts.algorithm == "ai-cbba" else opts.heuristic
    settle, period, dead = opts.timing(scn.n_agents)
    return Mission(
        mission_id=f"{scn.name[:40]}-{secrets.token_hex(4)}",
        scenario=scn.to_json(),
        algorithm=opts.algorithm,
        heuristic=heuristic,
        seed=opts.seed,
        fault=fault,
        settle_ms=settle,
        period_ms=period,
        dead_ms=dead,
        improve=opts.improve,
    )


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
    ``agent_ids``; reusable for several missions (each agent takes the newest mission).
    ``via`` and ``wrap`` (the fault campaign's): spawned agents that connect to another router,
    and agents run by another module (see :class:`~.procs.AgentProcesses`)."""

    def __init__(
        self,
        agent_ids: tuple[str, ...],
        opts: SwarmOptions,
        *,
        via: Mapping[str, str] | None = None,
        wrap: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        for a in agent_ids:
            check_chunk(a, "agents.id")
        self.agent_ids, self.opts = tuple(agent_ids), opts
        self.via, self.wrap = via, wrap
        # spawned agents get a fresh name; agents started by hand default to "default", as here
        self.keys = SwarmKeys(opts.swarm or ("default" if not opts.spawn else f"swarm-{secrets.token_hex(4)}"))
        self.transport: ZenohTransport | None = None
        self.procs: AgentProcesses | None = None
        self.router: subprocess.Popen[str] | None = None  # the router process this swarm started
        self.payload: bytes | None = None
        self.published_at = 0.0  # when the mission of the last run was first put (monotonic)
        self.t_spawn = self.t_alive = 0.0

    def __enter__(self) -> Swarm:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        opts = self.opts
        self.t_spawn = time.monotonic()
        if opts.spawn:  # the launcher imports while the router starts
            self.procs = AgentProcesses(
                "", self.keys.swarm, verbose=opts.verbose, zenoh=opts.zenoh, via=self.via, wrap=self.wrap
            )
        if opts.zenoh is not None:
            self.transport = ZenohTransport.open(opts.zenoh, default_mode="client")
            endpoint = (opts.zenoh.connect or ("",))[0]
        else:  # given endpoints, or a router process of its own (no Python of ours routes the swarm)
            if opts.connect:
                endpoint = opts.connect[0]
            else:
                self.router, endpoint = start_router_process(self.keys.swarm)
            connect = opts.connect or (endpoint,)
            self.transport = ZenohTransport.open(
                ZenohOptions(mode="client", connect=connect, no_multicast_scouting=True)
            )
        self.monitor = SwarmMonitor(self.transport, self.keys, self.agent_ids)
        self.transport.advertise(self.keys.mission, self.keys.assignment, self.keys.ask)
        self.transport.serve(self.keys.mission, lambda: self.payload)
        if self.procs is not None:
            self.procs.endpoint = endpoint
            for aid in self.agent_ids:
                self.procs.spawn(aid)
        try:
            wait_alive(self.monitor, set(self.agent_ids), opts.startup_timeout_s, self.procs)
        except TimeoutError as exc:
            raise TimeoutError(f"{exc}{self._live_swarms()}") from None
        self.t_alive = time.monotonic()

    def _live_swarms(self) -> str:
        """Where agents started by hand are, when they are not in this swarm: the swarm names
        with live agents on the router (a hint for ``--swarm``), or that there are none."""
        if self.procs is not None or self.transport is None:
            return ""
        try:
            keys = self.transport.live_tokens(f"{ROOT}/*/alive/*")
        except Exception:  # the hint is best effort: the timeout is the error
            return ""
        names = sorted({k.split("/")[1] for k in keys if k.count("/") == 3} - {self.keys.swarm})
        if names:
            return f" (swarm '{self.keys.swarm}'; agents are live in swarm {', '.join(names)}: give --swarm NAME)"
        return f" (swarm '{self.keys.swarm}'; no agent of any swarm is live on this router)"

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Stop every process this swarm started and close the session (idempotent)."""
        if self.procs is not None:
            self.procs.stop_all()
            self.procs = None
        if self.transport is not None:
            self.transport.close()
        if self.router is not None:
            stop_process(self.router)
            self.router = None

    def run(
        self, scn: Scenario, opts: SwarmOptions | None = None, on_tick: Callable[[RunState], None] | None = None
    ) -> tuple[dict[str, Any], int]:
        """Publish a mission of ``scn`` and watch it: the last published result and its exit code
        (docs/formats.md, Verdict and exit codes: 0, 1, 3 or 130)."""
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
        run = RunState(
            t_spawn=self.t_spawn,
            t_alive=self.t_alive,
            t_publish=time.monotonic(),
            net_until=faults_settle_by(mission, opts),
        )
        hold_s = mission.dead_ms / 1000.0
        publish = self._publisher(scn, opts, mission.mission_id, run, predictions)
        self.transport.put(self.keys.mission, self.payload)
        self.published_at = time.monotonic()
        try:
            converged = watch(self.monitor, self.procs, run, opts, on_tick, hold_s)
            snap = self._fresh(run.snapshot or self.monitor.snapshot(), mission)
            if run.superseded_by is not None:  # no assignment of ours: the agents run another mission
                run.snapshot, run.revision = snap, run.revision + 1
                run.last_result = collect_result(scn, opts, self.monitor, run, False, time.monotonic())
            elif not converged or snap.state_key != run.published_key:
                publish(snap, converged)
            assert run.last_result is not None
            gone = killed(run, scn.agent_index)
            if awaited(run.snapshot or snap, gone):
                wait = 2 * hold_s if opts.linger_s is None else opts.linger_s
                linger(self.monitor, run, publish, time.monotonic() + wait, hold_s, gone)
        except KeyboardInterrupt as exc:
            run.interrupted, run.interrupted_by = True, getattr(exc, "signal", "SIGINT")
            publish(run.snapshot or self.monitor.snapshot(), False)
        result = run.last_result
        assert result is not None
        return result, exit_code(result)

    def _fresh(self, snap: Snapshot, mission: Mission) -> Snapshot:
        """``snap`` with every live agent's current counters (statuses are sent on change, so the
        result's counters are asked for), unless the state moved on meanwhile or an agent's fresh
        status is not settled any more (a neighbour's beat that overtook its bid made its view
        look new for a moment): the result then keeps the statuses its verdict was judged on."""
        self.monitor.refresh(max(REFRESH_S, 3 * mission.period_ms / 1000.0))
        now = self.monitor.snapshot()
        return now if now.state_key == snap.state_key and now.settled >= snap.settled else snap

    def _publisher(
        self, scn: Scenario, opts: SwarmOptions, mission_id: str, run: RunState, predictions: dict[str, float] | None
    ) -> Callable[..., None]:
        """A function that publishes the assignment of a snapshot as the next revision."""

        def publish(snap: Snapshot, converged: bool = True) -> None:
            run.snapshot, run.revision = snap, run.revision + 1
            result = collect_result(scn, opts, self.monitor, run, converged, time.monotonic())
            v = result["verdict"]
            run.revisions.append(
                {
                    "revision": run.revision,
                    "t_s": round(time.monotonic() - run.t_publish, 4),
                    "ok": v["ok"],
                    "exit_code": v["exit_code"],
                    "reasons": v["reasons"],
                }
            )
            result["metrics"]["revisions"] = list(run.revisions)
            if predictions is not None:
                result["predictions"] = predictions
            if not v["ok"] and self.procs is not None:
                for aid, row in result["metrics"]["per_agent"].items():
                    if not row.get("reported"):
                        row["log"] = self.procs.log_tail(aid, 2)
            assert self.transport is not None
            self.transport.put(self.keys.assignment, encode_assignment(mission_id, result))
            run.published_key, run.last_result = snap.state_key, result

        return publish


def run_swarm(
    scn: Scenario, opts: SwarmOptions, on_tick: Callable[[RunState], None] | None = None
) -> tuple[dict[str, Any], int]:
    """One swarm run of ``scn`` (start, one mission, stop): the result and the exit code (0, 1, 3, 130);
    with ``opts.events`` or ``opts.drive_speed``, then a live run (``live_run.py``) in ``result["live"]``."""
    for _, _, aid in opts.schedule:
        if aid not in scn.agent_index:
            raise ValueError(f"kill: unknown agent '{aid}'")
    with Swarm(scn.agent_ids, opts) as swarm:
        result, code = swarm.run(scn, opts, on_tick)
        if (opts.events or opts.drive_speed) and code == 0:  # a live run on the agreed swarm
            from .live_run import LiveRun

            result["live"] = live = LiveRun(swarm, opts.events, opts.drive_speed, opts.timeout_s).run()
            code = int(live["exit_code"])
        return result, code
