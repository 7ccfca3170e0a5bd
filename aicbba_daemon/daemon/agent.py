"""The agent daemon: a thin asynchronous loop around the engine's pure step (docs/protocol.md).

Transport callbacks only store into a bounded :class:`~.inbox.Inbox` (the newest bid per
sender, rate-capped; a short event queue). One thread does everything else, in bounded slices:
each tick handles at most :data:`MAX_EVENTS_PER_TICK` missions or assignments, decodes at most
:data:`MAX_BIDS_PER_TICK` bids, then always runs membership, the due deliveries, the engine
step, the broadcast and the status, so bid traffic can never starve heartbeats. A received
bid passes the partition and topology filters and the seeded fault injector (on the receive
side, so it works across hosts) and waits in a delivery heap. An agent that finds it sent no
heartbeat for longer than the others' timeout (SIGSTOP, a hung host) knows they released it:
it drops its claims and bids afresh.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from ..core.model import Scenario
from ..core.validate import ParseMemo, scenario_from_dict
from ..transport.beats import MAX_ASK_BYTES, MAX_BEAT_BYTES, decode_ask
from ..transport.deltas import encode_next
from ..transport.joins import MAX_JOIN_BYTES
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.phases import MAX_PHASE_BYTES
from ..transport.plans import MAX_PROGRESS_BYTES, decode_progress
from ..transport.wire import (
    MAX_ASSIGNMENT_BYTES,
    MAX_MESSAGE_BYTES,
    MAX_MISSION_BYTES,
    MissionMismatch,
    WireError,
    bid_size_bound,
    decode_assignment,
    decode_mission,
    encode_mission,
    encode_status,
)
from . import malloc
from .admit import admit_bid
from .beacon import Beacon
from .config import AgentConfig, check_faults
from .fence import DuplicateId, Fence, already_live
from .fetch import AskSchedule, find_mission
from .inbox import WAITING, Inbox, Snapshot, UnknownMissions
from .joins import Joiner
from .mission import MissionRun, mission_heuristic
from .phasing import PhaseBox, PhaseDriver
from .plans import PlanBoard

__all__ = ["AgentDaemon", "DuplicateId"]

log = logging.getLogger("aicbba.agent")
MAX_WAIT_S = 0.05
MAX_BIDS_PER_TICK = 64
MAX_EVENTS_PER_TICK = 2  # a mission may take milliseconds to decode and check
MAX_TOKENS = 4096
RECENT_MISSIONS = 64
TRIM_PERIOD_S = 1.0


class AgentDaemon:
    """One agent daemon on ``transport``; call :meth:`start` then :meth:`run` (or :meth:`tick`).
    ``clock`` (monotonic seconds) schedules everything; ``wall`` (seconds) stamps the engine."""

    def __init__(
        self,
        config: AgentConfig,
        transport: Transport,
        *,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.config, self.transport = config, transport
        self.keys = SwarmKeys(config.swarm)
        self.clock, self.wall = clock, wall
        self.inbox = Inbox(config.id, clock)
        self.tokens: set[str] = set()
        self.run_: MissionRun | None = None
        self.mission_ids: dict[str, None] = {}
        self.loop_counters: Counter[str] = Counter()
        self.assignments = 0
        self.stop = threading.Event()
        self._last_warning, self.asks = -1e9, AskSchedule()  # asks: when one with no mission asks again
        self._base: Snapshot | None = None
        self.unknown = UnknownMissions(clock)
        self.beacon = Beacon(lambda data: transport.put(self.keys.beat(config.id), data), clock)
        self._arrived = 0.0  # when the beat being dispatched arrived
        self.on_final: Callable[[Scenario, str, dict[str, Any]], None] | None = None  # (scn, mission, result)
        self.twin: DuplicateId | None = None  # set (and the daemon stopped) when a twin runs
        self.fence = Fence(transport, self.keys, config.id, self._fenced)
        self.plans = PlanBoard(transport, self.keys, config.id, wall)
        self.joiner = Joiner(config.id, self.keys, config.describe)
        self.phase_box = PhaseBox(self.inbox.ready.set)  # improvement-phase messages (``phasing.py``)
        self.parsed = ParseMemo()
        self.phaser: PhaseDriver | None = None

    @property
    def counters(self) -> Counter[str]:
        """This mission's counters so far: the loop's and the inbox's (per kind and key)."""
        c = Counter(self.loop_counters)
        c.update(self.inbox.counters())
        b = self.beacon
        c["beats_sent"], c["beat_bytes"], c["beat_gap_max_ms"] = b.sent, b.bytes, int(b.gap_max * 1000)
        c["plans_sent"], c["plan_bytes"] = self.plans.sent, self.plans.bytes
        c.update(self.phaser.figures if self.phaser is not None else {})
        return c

    # ------------------------------------------------------------------ wiring
    def start(self) -> None:
        """Refuse to start when another daemon holds this id's liveliness token (:class:`DuplicateId`);
        subscribe, declare the keys it puts on and its holder token, look for a twin started at the
        same instant (:mod:`.fence`: the loser stops, :attr:`twin` says why), ask the swarm for
        its mission (:mod:`.fetch`), and declare ``alive/<id>`` last."""
        t, k, box = self.transport, self.keys, self.inbox
        if self.fence.taken():  # asked first: see docs/protocol.md
            raise already_live(self.config.id, self.config.swarm)
        t.subscribe(k.mission, box.on_event("mission"), max_bytes=MAX_MISSION_BYTES, keep=WAITING)
        t.subscribe(k.bid(), box.on_bid, max_bytes=MAX_MESSAGE_BYTES)
        t.subscribe(k.assignment, box.on_event("assignment"), max_bytes=MAX_ASSIGNMENT_BYTES, keep=WAITING)
        t.subscribe(k.beat(), box.on_beat, max_bytes=MAX_BEAT_BYTES)
        t.subscribe(k.ask, box.on_event("ask"), max_bytes=MAX_ASK_BYTES, keep=WAITING)
        t.subscribe(k.progress(self.config.id), box.on_event("progress"), max_bytes=MAX_PROGRESS_BYTES, keep=WAITING)
        t.subscribe(k.join(), box.on_event("join"), max_bytes=MAX_JOIN_BYTES, keep=WAITING)
        t.subscribe(k.phase(), self.phase_box.on_phase, max_bytes=MAX_PHASE_BYTES)
        t.watch_tokens(k.alive(), box.on_token)
        self.fence.declare()
        own = (k.bid, k.beat, k.status, k.join, k.phase)
        t.advertise(*(key(self.config.id) for key in own))
        self.plans.declare()
        self.fence.watch(self.stop)
        self._ask_for_mission()
        # last: a token counts as live for two heartbeat timeouts before a first word is heard
        t.declare_token(k.alive(self.config.id))

    def run(self, stop: threading.Event | None = None) -> None:
        """Loop until ``stop`` (or :attr:`stop`) is set."""
        stop = stop or self.stop
        next_trim = self.clock()
        self.beacon.start()
        try:
            while not stop.is_set() and not self.stop.is_set():
                self.tick()
                if self.clock() >= next_trim:  # floods of large payloads must not leave memory behind
                    malloc.trim()
                    next_trim = self.clock() + TRIM_PERIOD_S
        finally:
            self._farewell()
            self.beacon.stop()

    def _farewell(self) -> None:
        """Stopping (a leave): the state once more, in full: the others learn what its robot finished last."""
        run = self.run_
        if run is not None and run.session.state.steps:
            run.outbox.request()
            self._broadcast(run, self.clock())

    def tick(self, max_wait: float = MAX_WAIT_S) -> None:
        """Wait for input (at most until the next deadline), handle a bounded slice of it, then do
        the due work (always: membership, deliveries, step, broadcast, status)."""
        nxt = self.run_.next_deadline() if self.run_ is not None else self.clock() + max_wait
        nxt = min(nxt, self.phaser.next_deadline()) if self.phaser is not None else nxt
        self.inbox.wait(min(max_wait, nxt - self.clock()))
        for kind, key, payload, base in self.inbox.take_events(MAX_EVENTS_PER_TICK):
            self._base = base  # a mission taken now counts from when it arrived
            self.dispatch(kind, key, payload)
        self._base = None
        if not self.mission_ids and self.clock() >= self.asks.at:  # none read yet: ask again (fetch.py)
            self._ask_for_mission()
        self.inbox.read()
        self.inbox.judge_oversize()
        for key in self.unknown.expired():
            self.inbox.count("foreign_mission", key)
        for aid, alive in self.inbox.take_tokens():
            self._on_token(aid, alive)
        for aid, payload, at in self.inbox.take_beats():
            self._arrived = at
            self.dispatch("beat", self.keys.beat(aid), payload)
        for aid, payload in self.inbox.take_bids(MAX_BIDS_PER_TICK):
            self.dispatch("bid", self.keys.bid(aid), payload)
        for aid, payload in self.phase_box.take():
            self.dispatch("phase", self.keys.phase(aid), payload)
        own = self.inbox.take_own()
        if own is not None and self.run_ is not None:
            self._twin_bid(self.run_, own)
        if self.run_ is not None:
            self._work(self.run_, self.clock())

    def _ask_for_mission(self) -> None:
        """Queue what the swarm answers for its mission now (:func:`.fetch.find_mission`)."""
        for payload in find_mission(self.transport, self.keys, self.config.id, self.tokens):
            self.inbox.on_event("mission")(self.keys.mission, payload)
        self.asks.asked(self.clock())

    # ------------------------------------------------------------------ input
    def dispatch(self, kind: str, key: str, payload: bytes) -> None:
        """Handle one message of ``kind`` (bid, mission, assignment); a bad one is counted per kind
        and key and dropped; a well-formed one of another mission is ``stale_mission`` (one of the
        recent ones) or ``foreign_mission`` (one not read yet, or a stranger's)."""
        try:
            getattr(self, f"_on_{kind}")(key, payload)
        except MissionMismatch as exc:
            if exc.got in self.mission_ids:
                self.inbox.count("stale_mission", key)
            else:  # held: its mission may arrive within a grace (then it was early, not foreign)
                self.unknown.hold(exc.got, key, kind, payload)
        except Exception as exc:  # never let a message crash the daemon: count it and drop it
            self.inbox.count(getattr(exc, "counter", f"invalid_{kind}"), key)
            quiet = kind != "mission" and isinstance(exc, (WireError, ValueError))
            self._log(logging.DEBUG if quiet else logging.WARNING, "dropped a bad %s message on %s: %s", kind, key, exc)

    def _log(self, level: int, fmt: str, *args: object) -> None:
        """Log, with warnings at most once a second (a flood of bad missions must not flood the log)."""
        now = self.clock()
        if level >= logging.WARNING:
            if now - self._last_warning < 1.0:
                return
            self._last_warning = now
        log.log(level, fmt, *args)

    def _fenced(self, exc: DuplicateId) -> None:
        self.twin = exc
        self.stop.set()

    def _on_token(self, aid: str, alive: bool) -> None:
        if alive and len(self.tokens) < MAX_TOKENS:
            self.tokens.add(aid)
        elif not alive:
            self.tokens.discard(aid)
        run = self.run_
        if run is not None and aid in run.scn.agent_index and aid != self.config.id:
            run.session.token(run.scn.agent_index[aid], alive, self.clock())

    def _on_mission(self, key: str, payload: bytes) -> None:
        mission = decode_mission(payload)
        if mission.mission_id in self.mission_ids:
            return
        early, replay = self.unknown.arrived(mission.mission_id)
        scn = scenario_from_dict(mission.scenario, self.parsed)  # a child repeats most of its parent
        fault = check_faults({**mission.fault, **self.config.faults}, "fault")
        index = scn.agent_index.get(self.config.id)
        run = None
        if index is not None:
            run = MissionRun(mission, scn, index, mission_heuristic(mission, scn), fault, self.tokens, self.clock())
        carried = run is not None and run.inherit(self.run_)
        self.mission_ids[mission.mission_id] = None
        while len(self.mission_ids) > RECENT_MISSIONS:
            del self.mission_ids[next(iter(self.mission_ids))]
        self.loop_counters = Counter()
        self.inbox.set_mission(
            frozenset(scn.agent_ids) if run else frozenset(),
            bid_size_bound(mission.mission_id, scn.n_agents, scn.n_tasks),
            self._base,
        )
        self.run_ = run
        self.phase_box.set_mission(frozenset(scn.agent_ids) if run else frozenset())
        put = self.transport.put
        self.phaser = None if run is None else PhaseDriver(run, lambda data: put(self.keys.phase(self.config.id), data))
        self.beacon.reset()
        self.inbox.count_n("early", early)  # its bids came before it: not suspicious
        if run is None:
            joined = self.joiner.own(mission)  # a newcomer with its robot's description joins it
            if joined is not None:
                self._on_mission(key, encode_mission(joined))
            else:
                log.warning("mission %s has no agent '%s': idle", mission.mission_id, self.config.id)
            return
        how = f"heuristic {run.heuristic}" + (", carried over from its parent" if carried else "")
        log.info("mission %s: agent %d of %d, %s", mission.mission_id, index, scn.n_agents, how)
        self.plans.hold(payload)
        self._beat(run)
        self.beacon.send()  # on the mission at once: the others hear us before our first step
        self._arrived = self.clock()
        for kind, key, data in replay:  # what its agents said before we read the mission
            self.dispatch(kind, key, data)

    def _on_bid(self, key: str, payload: bytes) -> None:
        """A bid arrived: see :func:`.admit.admit_bid`."""
        if (run := self.run_) is not None:
            admit_bid(run, key, payload, self.clock(), int((self.wall() + run.skew_s) * 1000), self.loop_counters)

    def _on_phase(self, key: str, payload: bytes) -> None:
        """An improvement-phase message of another agent (``phasing.py``)."""
        if self.phaser is not None:
            self.phaser.hear(SwarmKeys.last_chunk(key), payload, self.clock())

    def _on_beat(self, key: str, payload: bytes) -> None:
        """A beat of another agent, arrived at :attr:`_arrived` (see :meth:`MissionRun.hear_beat`)."""
        run = self.run_
        k = None if run is None else run.scn.agent_index.get(SwarmKeys.last_chunk(key))
        if run is not None and k is not None and k != run.index:
            run.hear_beat(k, payload, self._arrived, self.loop_counters)

    def _on_ask(self, key: str, payload: bytes) -> None:
        """The orchestrator asks for statuses: ours is sent at the next tick when it is asked for."""
        run = self.run_
        if run is None:
            return
        agents = decode_ask(payload, mission=run.mission.mission_id, n_agents=run.scn.n_agents)
        if not agents or run.index in agents:
            run.asked = True

    def _on_progress(self, key: str, payload: bytes) -> None:
        """Its robot's progress (docs/live.md): ``started`` locks a task, ``failed`` frees it."""
        if self.run_ is not None:
            p = decode_progress(payload, agent=self.config.id)
            self.loop_counters[self.run_.progress(p, self.clock(), self.wall())] += 1

    def _on_join(self, key: str, payload: bytes) -> None:
        """A newcomer's join (docs/live.md, "Agents join"): run the mission with it joined."""
        joined = None if self.run_ is None else self.joiner.heard(self.run_.mission, key, payload)
        if joined is not None:
            self._on_mission(key, encode_mission(joined))
            self.loop_counters["joins"] += 1  # in the joined mission's counters

    def _twin_bid(self, run: MissionRun, payload: bytes) -> None:
        """A well-formed bid of this mission and this agent's index that this daemon did not put:
        another daemon runs with this id (started at the same time: see docs/protocol.md, "One
        daemon per id"), or a holder of its identity forges; counted ``twin_bid`` on our key."""
        if run.own_bid(payload):
            self.inbox.count("twin_bid", self.keys.bid(self.config.id))
            self._log(logging.WARNING, "another daemon bids as agent '%s' in this swarm", self.config.id)

    def _on_assignment(self, key: str, payload: bytes) -> None:
        if (run := self.run_) is None:
            return
        result = decode_assignment(payload, mission=run.mission.mission_id)
        self.assignments += 1
        log.info("final assignment of mission %s received", run.mission.mission_id)
        if self.on_final is not None:
            self.on_final(run.scn, run.mission.mission_id, result)
        if self.config.once:
            self.stop.set()

    # ------------------------------------------------------------------ work
    def _work(self, run: MissionRun, now: float) -> None:
        """The session's rules at ``now``: scheduled events, liveness, the step on the due bids
        (gathered), the broadcast, the status."""
        session = run.session
        for ev in run.schedule.due(now - run.t0):
            run.apply(ev)
            log.info("scheduled %s at %.2f s", ev.kind, ev.at_s)
        self._membership(run, now)
        inbox = run.due(now, self.loop_counters) if run.gather_until(now) <= now else []
        phaser, stamp = self.phaser, int((self.wall() + run.skew_s) * 1000)  # the skewed wall-clock ms
        if session.wants_step(bool(inbox), now) and not (phaser is not None and phaser.holds()):
            session.step(inbox, stamp, now)
        if phaser is not None:
            phaser.work(now, stamp)
        if session.bid_due(now):
            self._broadcast(run, now)
        busy = phaser is not None and phaser.pending()  # the state awaits its improvement phase
        self._report(run, now, busy)
        heard = not run.unseen(self.tokens)  # no plan before every live agent's full bid came
        self.plans.update(run.mission.mission_id, run.scn, session, now, heard=heard, busy=busy)
        self.joiner.due(now, run.unheard(self.tokens), self.transport.put)
        self._beat(run)

    def _beat(self, run: MissionRun) -> None:
        """Hand the beacon the current beat (sent inline when due and no thread runs)."""
        self.beacon.offer(run.beat(), run.session.timing.beat_s)

    def _membership(self, run: MissionRun, now: float) -> None:
        run.session.beat_sent(self.beacon.last_sent)
        swept = run.session.sweep(now)
        if swept.stalled_s is not None:
            dead_s = run.session.timing.dead_s
            log.warning(
                "stalled for %.1f s (heartbeat timeout %.1f s): claims dropped, bidding afresh", swept.stalled_s, dead_s
            )
            self.loop_counters["stalls"] += 1
            run.stalled()
        run.swept(swept)
        for k, why in swept.departed:
            self.loop_counters["departures"] += 1
            log.info("agent %s departed (%s): its tasks are released", run.scn.agent_ids[k], why)

    def _broadcast(self, run: MissionRun, now: float) -> None:
        data = encode_next(run.outbox, run.session.message(), run.mission.mission_id, now)
        self.inbox.sending(data)
        self.transport.put(self.keys.bid(self.config.id), data)
        self.loop_counters["bids_sent"] += 1
        self.loop_counters["bytes_sent"] += len(data)
        run.session.sent(now)

    def _report(self, run: MissionRun, now: float, busy: bool = False) -> None:
        """Publish the status when settlement, the live set or (once settled) the digest changed,
        or when the orchestrator asked for it (docs/protocol.md, "status")."""
        st = run.status(self.config.id, lambda: self.counters, now, busy)
        if st is None:
            return
        data = encode_status(st)
        self.transport.put(self.keys.status(self.config.id), data)
        self.loop_counters["status_sent"] += 1
        self.loop_counters["status_bytes"] += len(data)
