"""The agent daemon: a thin asynchronous loop around the engine's pure step (docs/protocol.md).

Transport callbacks only enqueue; one thread does everything else. A received bid passes the
topology filter and the seeded fault injector (drop, delay, duplicate: on the receive side, so it
works across hosts) and waits in a delivery heap. The loop steps the engine on whatever is due,
broadcasts when its state changed and every ``period_ms`` anyway (lost messages heal), reports
its status (also the heartbeat), releases departed agents' tasks and detects its settlement:
its own state and every live neighbour's bids unchanged for ``settle_ms``.
"""

from __future__ import annotations

import heapq
import logging
import queue
import threading
import time
from collections import Counter
from typing import Callable

from ..core.cbba import AgentState, BidMessage, changed, digest
from ..core.model import Scenario, scenario_from_dict
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.wire import (MAX_QUIET_MS, MAX_ROUNDS, Mission, Status, WireError, decode_assignment,
                              decode_bid, decode_mission, encode_bid, encode_status)
from .config import AgentConfig, check_faults
from .mission import MissionRun

log = logging.getLogger("aicbba.agent")
MAX_WAIT_S = 0.05


class AgentDaemon:
    """One agent daemon on ``transport``; call :meth:`start` then :meth:`run` (or :meth:`tick`)."""

    def __init__(self, config: AgentConfig, transport: Transport, *,
                 clock: Callable[[], float] = time.monotonic, wall: Callable[[], float] = time.time) -> None:
        self.config, self.transport = config, transport
        self.keys = SwarmKeys(config.swarm)
        self.clock, self.wall = clock, wall
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.tokens: set[str] = set()
        self.run_: MissionRun | None = None
        self.mission_ids: set[str] = set()
        self.counters: Counter[str] = Counter()
        self.assignments = 0
        self.stop = threading.Event()

    # ------------------------------------------------------------------ wiring
    def start(self) -> None:
        """Subscribe, declare the liveliness token, and fetch a mission already announced."""
        t, k, q = self.transport, self.keys, self.inbox
        t.subscribe(k.mission, lambda key, p: q.put(("mission", key, p)))
        t.subscribe(k.bid(), lambda key, p: q.put(("bid", key, p)))
        t.subscribe(k.assignment, lambda key, p: q.put(("assignment", key, p)))
        t.watch_tokens(k.alive(), lambda key, alive: q.put(("token", key, alive)))
        t.declare_token(k.alive(self.config.id))
        for payload in t.fetch(k.mission, 2.0):
            q.put(("mission", k.mission, payload))

    def run(self, stop: threading.Event | None = None) -> None:
        """Loop until ``stop`` (or :attr:`stop`) is set."""
        stop = stop or self.stop
        while not stop.is_set() and not self.stop.is_set():
            self.tick()

    def tick(self, max_wait: float = MAX_WAIT_S) -> None:
        """Wait for input (at most until the next deadline), handle it, then do due work."""
        try:
            item = self.inbox.get(timeout=max(0.0, min(max_wait, self._next_deadline() - self.clock())))
            self._dispatch(item)
            while True:
                self._dispatch(self.inbox.get_nowait())
        except queue.Empty:
            pass
        if self.run_ is not None:
            self._work(self.run_, self.clock())

    # ------------------------------------------------------------------ input
    def _dispatch(self, item: tuple) -> None:
        kind, key, payload = item
        try:
            getattr(self, f"_on_{kind}")(key, payload)
        except Exception as exc:  # never let a message crash the daemon: count it and drop it
            self.counters[f"invalid_{kind}"] += 1
            self.counters["invalid"] += 1
            quiet = kind != "mission" and isinstance(exc, (WireError, ValueError))
            level = logging.DEBUG if quiet else logging.WARNING
            log.log(level, "dropped a bad %s message on %s: %s", kind, key, exc)

    def _on_token(self, key: str, alive: bool) -> None:
        aid = SwarmKeys.last_chunk(key)
        (self.tokens.add if alive else self.tokens.discard)(aid)
        run = self.run_
        if run is not None and aid in run.scn.agent_index and aid != self.config.id:
            run.members.set_token(run.scn.agent_index[aid], alive, self.clock())

    def _on_mission(self, key: str, payload: bytes) -> None:
        mission = decode_mission(payload)
        if mission.mission_id in self.mission_ids:
            return
        scn = scenario_from_dict(mission.scenario)
        fault = check_faults({**mission.fault, **self.config.faults}, "fault")
        self.mission_ids.add(mission.mission_id)
        if self.config.id not in scn.agent_index:
            log.warning("mission %s has no agent '%s': idle", mission.mission_id, self.config.id)
            self.run_ = None
            return
        index = scn.agent_index[self.config.id]
        heuristic = self._heuristic(mission, scn)
        self.counters = Counter()
        self.run_ = MissionRun(mission, scn, index, heuristic, fault, self.tokens, self.clock())
        log.info("mission %s: agent %d of %d, heuristic %s", mission.mission_id, index, scn.n_agents, heuristic)

    @staticmethod
    def _heuristic(mission: Mission, scn: Scenario) -> str:
        if mission.heuristic != "auto" and mission.algorithm != "ai-cbba":
            return mission.heuristic
        from ..learned import select_heuristic  # lazy: only AI-CBBA missions need the model

        return select_heuristic(scn)[0]

    def _sender(self, run: MissionRun, key: str, index: int) -> bool:
        """Whether the key's agent id is the message's sender (a forged sender is rejected)."""
        if run.scn.agent_index.get(SwarmKeys.last_chunk(key)) != index:
            raise WireError(f"sender: index {index} does not match key '{key}'")
        return index != run.index

    def _on_bid(self, key: str, payload: bytes) -> None:
        """A bid arrived: it is the sender's heartbeat; a repeat of the last delivered one is
        skipped undecoded; others pass the topology filter and the fault injector."""
        run = self.run_
        if run is None or SwarmKeys.last_chunk(key) == self.config.id:
            return
        now = self.clock()
        k = run.scn.agent_index.get(SwarmKeys.last_chunk(key))
        if k is not None and run.last_delivered.get(k) == payload:
            run.members.beat(k, now)
            self.counters["repeats"] += 1
            return
        msg = decode_bid(payload, mission=run.mission.mission_id, n_agents=run.scn.n_agents,
                         n_tasks=run.scn.n_tasks)
        if not self._sender(run, key, msg.sender):
            return
        run.members.beat(msg.sender, now)
        self.counters["bids_received"] += 1
        if msg.sender not in run.neighbors:
            self.counters["filtered"] += 1
            return
        for delay in run.injector.deliveries():
            heapq.heappush(run.heap, (now + delay / 1000.0, next(run.seq), msg, payload))

    def _on_assignment(self, key: str, payload: bytes) -> None:
        run = self.run_
        if run is None:
            return
        decode_assignment(payload, mission=run.mission.mission_id)
        self.assignments += 1
        log.info("final assignment of mission %s received", run.mission.mission_id)
        if self.config.once:
            self.stop.set()

    # ------------------------------------------------------------------ work
    def _next_deadline(self) -> float:
        run = self.run_
        if run is None:
            return self.clock() + MAX_WAIT_S
        nxt = min(run.next_bid, run.next_status)
        if run.heap:
            nxt = min(nxt, run.heap[0][0])
        if not run.settled:
            nxt = min(nxt, self._quiet_since(run) + run.mission.settle_ms / 1000.0)
        return nxt

    def _work(self, run: MissionRun, now: float) -> None:
        self._membership(run, now)
        inbox = self._due(run, now)
        if inbox or run.dirty:
            new = self._step(run, inbox)
            moved = run.state.steps == 0 or changed(run.state, new)
            run.state, run.dirty = new, False
            if moved:
                run.last_change = now
                self._broadcast(run, now)
        if now >= run.next_bid:
            self._broadcast(run, now)
        self._report(run, now)

    def _step(self, run: MissionRun, inbox: list[BidMessage]) -> AgentState:
        """The engine's pure step at this agent's wall-clock milliseconds (a release makes the
        engine rebuild even with an empty inbox)."""
        return run.engine.step(run.state, inbox, int(self.wall() * 1000))[0]

    def _membership(self, run: MissionRun, now: float) -> None:
        if now - run.last_tick > run.mission.dead_ms / 2000.0:  # we were stalled, not the others:
            run.members.heard = [max(h, now) for h in run.members.heard]  # give them a fresh grace
        run.last_tick = now
        run.members.beat(run.index, now)
        departed, joined = run.members.sweep(now)
        for k in departed:
            if k != run.index:
                run.state = run.engine.release_agent(run.state, k)
                run.nb_digest.pop(k, None)
                run.last_delivered.pop(k, None)  # hear it afresh if it comes back
                run.dirty, run.last_change = True, now
                self.counters["departures"] += 1
                log.info("agent %s departed: its tasks are released", run.scn.agent_ids[k])
        if joined and run.state.steps:
            run.next_bid = now  # greet newcomers with our state at once
            run.last_change = now

    def _due(self, run: MissionRun, now: float) -> list[BidMessage]:
        """Pop the deliveries that are due, skipping exact repeats of a sender's last delivery and
        messages that agree with this agent's own (y, z): those carry nothing but newer clock
        stamps, and skipping them lets a settled swarm fall silent; the next disagreeing message
        of that sender brings its whole clock vector anyway."""
        inbox: list[BidMessage] = []
        mine = digest(run.state) if run.state.steps else ""
        while run.heap and run.heap[0][0] <= now:
            _, _, msg, payload = heapq.heappop(run.heap)
            if run.last_delivered.get(msg.sender) == payload:
                self.counters["repeats"] += 1
                continue
            run.last_delivered[msg.sender] = payload
            d = digest(msg)
            if run.nb_digest.get(msg.sender, ("",))[0] != d:
                run.nb_digest[msg.sender] = (d, now)
            if d == mine:
                self.counters["agreeing"] += 1
                continue
            inbox.append(msg)
        self.counters["delivered"] += len(inbox)
        return inbox

    def _broadcast(self, run: MissionRun, now: float) -> None:
        data = encode_bid(run.engine.message(run.state), run.mission.mission_id)
        self.transport.put(self.keys.bid(self.config.id), data)
        self.counters["bids_sent"] += 1
        self.counters["bytes_sent"] += len(data)
        run.next_bid = now + run.mission.period_ms / 1000.0

    def _quiet_since(self, run: MissionRun) -> float:
        live_nb = run.neighbors & run.members.live
        changes = [run.nb_digest[j][1] for j in live_nb if j in run.nb_digest]
        if len(changes) < len(live_nb):
            return float("inf")  # not heard from every live neighbour yet
        return max([run.last_change, *changes])

    def _report(self, run: MissionRun, now: float) -> None:
        """Publish the status when settlement, the live set or (once settled) the digest changed,
        and every ``period_ms`` as the heartbeat."""
        run.settled = now - self._quiet_since(run) >= run.mission.settle_ms / 1000.0
        dig = digest(run.state)
        live = tuple(sorted(run.members.live | {run.index}))
        report = (dig if run.settled else "", run.settled, live)
        if report == run.last_report and now < run.next_status:
            return
        quiet = min(max(0, int((now - run.last_change) * 1000)), MAX_QUIET_MS)
        st = Status(run.mission.mission_id, self.config.id, run.index, dig, min(run.state.steps, MAX_ROUNDS),
                    run.settled, run.heuristic, run.state.path, self._counters(run), quiet, live,
                    run.state.y, run.state.z)
        data = encode_status(st)
        self.transport.put(self.keys.status(self.config.id), data)
        self.counters["status_sent"] += 1
        self.counters["status_bytes"] += len(data)
        run.last_report, run.next_status = report, now + run.mission.period_ms / 1000.0

    def _counters(self, run: MissionRun) -> dict[str, int]:
        c = dict(self.counters)
        c["dropped"] = run.injector.dropped
        c["duplicated"] = run.injector.duplicated
        c["heuristic_mismatches"] = run.state.heuristic_mismatches
        return c


def serve(config: AgentConfig, transport: Transport, stop: threading.Event | None = None) -> AgentDaemon:
    """Run one daemon on ``transport`` until ``stop`` is set (or its ``once`` mission ends); closes it."""
    daemon = AgentDaemon(config, transport)
    try:
        daemon.start()
        daemon.run(stop)
    finally:
        transport.close()
    return daemon
