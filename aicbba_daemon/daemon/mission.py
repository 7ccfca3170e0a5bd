"""One agent's part in one mission: its session (every decision, ``session/session.py``) and the
receive-side network emulation around it: fault injector, delivery heap, fault schedule
(partitions, heals, network changes) and its clock skew."""

from __future__ import annotations

import heapq
import itertools
import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..core.cbba import AgentState, BidMessage, CbbaEngine
from ..core.model import Scenario
from ..core.stamps import ADOPT_MARGIN_MS, StampGuard
from ..session.progress import done_task, fail_task, report_position, start_task
from ..session.rules import Rules, Timing, beat_interval
from ..session.session import AgentSession, Swept
from ..transport.beats import Beat, decode_beat
from ..transport.deltas import NULL_ID, Bases, Delta, Outbox, decode_any
from ..transport.faults import FaultConfig, FaultInjector
from ..transport.plans import Progress
from ..transport.wire import (
    MAX_COUNTER,
    MAX_COUNTERS,
    MAX_QUIET_MS,
    MAX_ROUNDS,
    Mission,
    Status,
    WireError,
)
from .refusals import ForgedSender
from .schedule import Event, FaultSchedule, check_delays, parse_schedule, parse_skews

log = logging.getLogger("aicbba.agent")

#: Payload bytes a delivery heap may hold (messages delayed by the injected latency).
MAX_HEAP_BYTES = 8 * 1024 * 1024
_FAULT_FIELDS = {"drop": "drop", "latency_ms": "latency", "jitter_ms": "jitter", "duplicate": "duplicate"}


def _neighbors(fault: dict[str, Any], index: int, n: int) -> set[int]:
    """This agent's neighbours from the mission's ``neighbors`` lists (all others when absent)."""
    lists = fault.get("neighbors")
    if lists is None:
        return set(range(n)) - {index}
    if not isinstance(lists, list) or len(lists) != n or not all(isinstance(x, list) for x in lists):
        raise ValueError("fault.neighbors: must hold one list per agent")
    mine = lists[index]
    if not all(isinstance(j, int) and 0 <= j < n and j != index for j in mine):
        raise ValueError("fault.neighbors: entries must be other agents' indices")
    return set(mine)


def _stamp_margin(fault: dict[str, Any], schedule: FaultSchedule) -> int:
    """The stamp bound's adopt margin (ms): :data:`ADOPT_MARGIN_MS` plus twice the largest injected
    delay (latency and jitter, the mission's own or a scheduled change's)."""
    delay = float(fault.get("latency_ms", 0.0)) + float(fault.get("jitter_ms", 0.0))
    for ev in schedule.events:
        net = dict(ev.net)
        delay = max(delay, float(net.get("latency_ms", 0.0)) + float(net.get("jitter_ms", 0.0)))
    return ADOPT_MARGIN_MS + int(2 * delay)


def mission_heuristic(mission: Mission, scn: Scenario) -> str:
    """The heuristic this agent bids with: the mission's, or the learned selector's pick for
    AI-CBBA (``auto``)."""
    if mission.heuristic != "auto" and mission.algorithm != "ai-cbba":
        return mission.heuristic
    from ..learned import select_heuristic  # lazy: only AI-CBBA missions need the model

    return select_heuristic(scn)[0]


class MissionRun:
    """One agent's part in one mission: its :class:`~aicbba_daemon.session.session.AgentSession`
    (every decision) and around it what emulates the network on the receive side: the fault
    injector, the delivery heap, the fault schedule (partitions, heals, network changes) and the
    clock skew.
    """

    def __init__(
        self,
        mission: Mission,
        scn: Scenario,
        index: int,
        heuristic: str,
        fault: dict[str, Any],
        tokens: set[str],
        now: float,
    ) -> None:
        n = scn.n_agents
        self.mission, self.scn, self.index, self.heuristic = mission, scn, index, heuristic
        check_delays(fault, "fault")
        self.schedule = FaultSchedule(parse_schedule(fault.get("schedule"), n))
        skews = parse_skews(fault.get("clock_skew_ms"), n)
        self.skew_s = skews[index] / 1000.0
        self.session = AgentSession(
            CbbaEngine(scn.problem, index, heuristic),
            now=now,
            timing=Timing(
                mission.period_ms / 1000.0,
                mission.dead_ms / 1000.0,
                mission.settle_ms / 1000.0,
                beat_interval(mission.dead_ms / 1000.0),
                takeover_s=mission.dead_ms / 1000.0,
            ),
            rules=Rules(on_change=True),
            neighbors=_neighbors(fault, index, n),
            tokens=[scn.agent_index[aid] for aid in tokens if aid in scn.agent_index],
            stamps=StampGuard(
                n, index, margin_ms=_stamp_margin(fault, self.schedule), offset_ms=max(skews) - skews[index]
            ),
        )
        faults = FaultConfig(**{f: fault.get(k, 0.0) for k, f in _FAULT_FIELDS.items()})
        self.injector = FaultInjector(faults, int(fault.get("seed", mission.seed)), stream=index)
        self.heap: list[tuple[float, int, BidMessage, bytes]] = []
        self.heap_bytes = 0
        self.seq = itertools.count()
        self.t0 = now
        self.last_report: tuple | None = None
        self.asked = False  # the orchestrator asked for our status
        self.rev = 0  # statuses sent in this mission
        self.outbox = Outbox()  # its own bids: full or delta (transport/deltas.py)
        self.bases = Bases(n, scn.n_tasks)  # the others' last full bids delivered: what their deltas apply to
        self.want: set[int] = set()  # agents whose delta came without its base: asked for a full bid
        self.greeting = True  # some live neighbour not heard yet (see swept)
        for ev in self.schedule.due(0.0):  # in force from receipt: before any bid of the mission is heard
            self.apply(ev)

    def inherit(self, parent: MissionRun | None) -> bool:
        """Carry ``parent``'s state when this mission is a live mission's child (docs/live.md,
        "Replan policies"): of ``parent`` itself, or of the mission ``parent`` derived from when
        newcomers joined (a sibling), agents matched by id; whether it did (else this run starts
        afresh)."""
        if parent is None or not self.mission.parent:
            return False
        if self.mission.parent not in (parent.mission.mission_id, parent.mission.parent):
            return False
        tasks, agents = (parent.scn.task_ids, self.scn.task_ids), (parent.scn.agent_ids, self.scn.agent_ids)
        self.session.inherit(parent.session, tasks, self.mission.replan, agents)
        return True

    def unseen(self, tokens: set[str]) -> bool:
        """Whether an agent of this mission with a liveliness token is unknown to us: no full bid
        of it delivered here yet (its view, finished tasks and locks included) and no digest of
        it equal to ours heard (then its view is ours). A dropped full bid of a settled agent is
        sent again while digests differ (``on_change``), so this ends. An agent on the other side of a
        partition in force is not waited for: nothing of it can be heard until the heal."""
        index, held, said, mine = (
            self.scn.agent_index,
            self.bases.held,
            self.session.nb_digest,
            self.session.own_digest(),
        )
        return any(
            index[a] not in held and said.get(index[a], ("",))[0] != mine
            for a in tokens
            if a in index and index[a] != self.index and self.session.hears(index[a])
        )

    def unheard(self, tokens: set[str]) -> bool:
        """Whether an agent of this mission with a liveliness token has not been heard on it yet."""
        index, said = self.scn.agent_index, self.session.nb_digest
        return any(index[a] not in said for a in tokens if a in index and index[a] != self.index)

    @property
    def engine(self) -> CbbaEngine:
        """The session's engine (rebuilt when its robot locks or fails a task)."""
        return self.session.engine

    @property
    def state(self) -> AgentState:
        """The session's engine state."""
        return self.session.state

    @property
    def settled(self) -> bool:
        """Whether the session's view settled."""
        return self.session.settled

    def apply(self, ev: Event) -> None:
        """Apply one scheduled event: a partition, a heal, or new fault-injection settings."""
        if ev.kind == "partition":
            self.session.group = next(g for g in ev.groups if self.index in g)
        elif ev.kind == "heal":
            self.session.group = None
        else:
            self.injector.config = replace(self.injector.config, **{_FAULT_FIELDS[k]: v for k, v in ev.net})

    def swept(self, swept: Swept) -> None:
        """After the liveness rules: newcomers hold no base of ours (the greeting is a full
        state), nor does a neighbour not heard on this mission yet (it may drop our bids as early
        ones until it reads the mission): our bids are full states until every live neighbour was
        heard, and once more then. Nothing is asked of a departed agent. A new incarnation
        (``AgentSession.reincarnate``) is logged."""
        s = self.session
        if swept.reincarnated:
            log.warning("cut off from most of the swarm and back: a new incarnation, its earlier claims dropped")
        if swept.joined or self.greeting:
            self.outbox.request()
        if self.greeting:
            self.greeting = any(k not in s.nb_digest for k in s.neighbors & s.members.live)
        self.want.difference_update(k for k, _ in swept.departed)

    def stalled(self) -> None:
        """The session found itself stalled: what was in flight to it is forgotten too."""
        self.heap.clear()
        self.heap_bytes = 0

    def rebuild(self, msg: BidMessage | Delta, counters: Counter[str]) -> tuple[BidMessage | None, BidMessage | None]:
        """The full bid a received bid stands for, and whether it is a full state (then also as
        the second item: it becomes its sender's base once delivered, see :meth:`enqueue`). A
        delta is applied to its base; (None, None), counted ``unbased`` and a full state asked for
        in the beats, when the base it names is not the one held (transport/deltas.py)."""
        if isinstance(msg, BidMessage):
            return msg, msg
        full = self.bases.apply(msg)
        if full is None:
            counters["unbased"] += 1
            self.want.add(msg.sender)
            return None, None
        counters["deltas_received"] += 1
        return full, (full if msg.base == NULL_ID else None)

    def enqueue(
        self, msg: BidMessage, payload: bytes, now: float, counters: Counter[str], base: BidMessage | None = None
    ) -> None:
        """Pass a received bid through the fault injector into the delivery heap (bounded in bytes).
        ``base``: the full bid as decoded, which becomes its sender's base when it is not dropped."""
        delivered = False
        for delay in self.injector.deliveries():
            if self.heap_bytes + len(payload) > MAX_HEAP_BYTES:
                counters["overflow"] += 1
                continue
            self.heap_bytes += len(payload)
            heapq.heappush(self.heap, (now + delay / 1000.0, next(self.seq), msg, payload))
            delivered = True
        if delivered and base is not None:
            self.bases.hold(base)
            self.want.discard(base.sender)

    def gather_until(self, now: float) -> float:
        """When the due bids should be stepped on (the session's gathering rule; inf when
        nothing is due)."""
        oldest = self.heap[0][0] if self.heap and self.heap[0][0] <= now else None
        return self.session.gather_until(oldest, lambda: [msg for at, _, msg, _ in self.heap if at <= now], now)

    def due(self, now: float, counters: Counter[str]) -> list[BidMessage]:
        """Pop the deliveries that are due; those the session skips (repeats, agreeing) are counted."""
        inbox: list[BidMessage] = []
        while self.heap and self.heap[0][0] <= now:
            _, _, msg, payload = heapq.heappop(self.heap)
            self.heap_bytes -= len(payload)
            skipped = self.session.accept(msg, payload, now)
            if skipped:
                counters[skipped] += 1
            else:
                inbox.append(msg)
        counters["delivered"] += len(inbox)
        return inbox

    def next_deadline(self) -> float:
        """The earliest time something is due (a rebroadcast, a status, a delivery, settlement,
        a scheduled event)."""
        nxt = self.t0 + self.schedule.next_at
        if self.heap:
            nxt = min(nxt, self.heap[0][0] + self.session.gather_wait())
        return self.session.next_deadline(nxt)

    def progress(self, p: Progress, now: float, wall_s: float = 0.0) -> str:
        """Apply its robot's progress (``session/progress.py``); the counter it counts under:
        ``progress_started`` / ``progress_done`` / ``progress_failed``, or ``progress_refused``
        (another mission, an unknown task, a task not in the agent's plan or not executing, a
        position of another dimension); ``progress_report`` for a report."""
        j = self.scn.task_index.get(p.task)
        if p.mission != self.mission.mission_id:
            return "progress_refused"
        if p.event == "report":
            why = report_position(self.session, p.position, p.energy, now)
        elif j is None:
            return "progress_refused"
        elif p.event == "failed":
            why = fail_task(self.session, j, now)
        else:
            why = (start_task if p.event == "started" else done_task)(self.session, j, now, int(wall_s + self.skew_s))
        return "progress_refused" if why is not None else f"progress_{p.event}"

    def own_bid(self, payload: bytes) -> bool:
        """Whether ``payload`` is a well-formed bid (either form) of this mission that names this agent's index."""
        try:
            msg = decode_any(
                payload, mission=self.mission.mission_id, n_agents=self.scn.n_agents, n_tasks=self.scn.n_tasks
            )
        except WireError:
            return False
        return msg.sender == self.index

    def hear_beat(self, k: int, payload: bytes, at: float, counters: Counter[str]) -> None:
        """Agent k's beat, arrived at ``at``: dropped across a partition, else decoded (a sender
        that is not its key's agent is refused) and heard by the session (heartbeat, stamp, digest)."""
        if not self.session.hears(k):
            counters["partitioned"] += 1
            return
        beat = decode_beat(payload, mission=self.mission.mission_id, n_agents=self.scn.n_agents)
        if beat.sender != k:
            raise ForgedSender(f"sender: index {beat.sender} does not match the key of agent {k}")
        counters["beats_received"] += 1
        self.session.heard_beat(k, beat.digest, beat.stamp, at)
        if self.index in beat.want:  # it lacks our base: a full bid, no sooner than a period after the last
            counters["fulls_asked"] += 1
            self.outbox.request()
            self.session.resend(max(at, self.outbox.base_at + self.session.timing.period_s))

    def beat(self) -> Beat:
        """This agent's beat now: its digest, its last status's revision, its own stamp."""
        st = self.session.state
        return Beat(
            mission_id=self.mission.mission_id,
            sender=self.index,
            digest=self.session.own_digest(),
            rev=self.rev,
            stamp=int(st.s[self.index]),
            want=tuple(sorted(self.want)),
        )

    def status(self, agent: str, counters: Callable[[], Counter[str]], now: float, busy: bool = False) -> Status | None:
        """The status to publish now, or None: one is due when settlement, the live set or (once
        settled) the digest changed, or when the orchestrator asked (:attr:`asked`). ``busy``: an
        improvement phase runs (``phasing.py``), so the state is not settled yet; ``counters``:
        called only when a status is due."""
        session = self.session
        settled, state = session.settle(now) and not busy, session.state
        dig = session.own_digest()
        live = session.live()
        report = (dig if settled else "", settled, live)
        if report == self.last_report and not self.asked:
            return None
        self.last_report, self.asked = report, False
        self.rev += 1
        return Status(
            mission_id=self.mission.mission_id,
            agent=agent,
            index=self.index,
            digest=dig,
            rounds=min(state.steps, MAX_ROUNDS),
            settled=settled,
            heuristic=self.heuristic,
            path=state.path,
            counters=self.status_counters(counters()),
            quiet_ms=min(max(0, int((now - session.last_change) * 1000)), MAX_QUIET_MS),
            live=live,
            rev=self.rev,
            y=state.y,
            z=state.z,
        )

    def status_counters(self, base: Counter[str]) -> dict[str, int]:
        """The counters a status carries: ``base`` (the loop's and the inbox's) and the fault
        injector's and engine's, clipped to the wire's ranges (the least-hit keyed counters
        dropped first, so a status stays decodable)."""
        c = Counter(base)
        c["dropped"] = self.injector.dropped
        c["duplicated"] = self.injector.duplicated
        c["heuristic_mismatches"] = self.state.heuristic_mismatches
        c["fulls_sent"], c["deltas_sent"] = self.outbox.fulls, self.outbox.deltas
        keyed = sorted((k for k in c if "/" in k), key=lambda k: c[k])
        for k in keyed[: max(0, len(c) - MAX_COUNTERS)]:
            del c[k]
        return {k: min(int(v), MAX_COUNTER) for k, v in c.items()}
