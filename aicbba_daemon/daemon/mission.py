"""One agent's part in one mission: engine state, fault injector, neighbours, liveness, timers,
the fault schedule (partitions, heals, network changes) and its clock skew."""

from __future__ import annotations

import heapq
import itertools
import math
from collections import Counter
from dataclasses import replace
from typing import Any

from ..core.cbba import BidMessage, CbbaEngine, digest
from ..core.model import Scenario
from ..core.stamps import ADOPT_MARGIN_MS, StampCheck, StampGuard
from ..transport.faults import FaultConfig, FaultInjector
from ..transport.wire import MAX_COUNTER, MAX_COUNTERS, Mission
from .membership import Membership
from .schedule import Event, FaultSchedule, check_delays, parse_schedule, parse_skews

#: Payload bytes a delivery heap may hold (messages delayed by the injected latency).
MAX_HEAP_BYTES = 8 * 1024 * 1024
#: Gathering (docs/protocol.md, "Where the time goes"): a step waits until bids are due from at
#: least this fraction of the live neighbours, or until the oldest due bid has waited
#: :data:`GATHER_PERIODS` of a period; a first step, a release or a stall never waits.
GATHER_FRACTION = 0.5
GATHER_PERIODS = 0.1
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


class MissionRun:
    """One agent's part in one mission: engine state, fault injector, neighbours, liveness.

    ``group`` is the set of agents this one can hear under the current partition (None: no
    partition); ``departed`` the agents it released and has not heard from since.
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
        self.stamps = StampGuard(
            n, index, margin_ms=_stamp_margin(fault, self.schedule), offset_ms=max(skews) - skews[index]
        )
        self.engine = CbbaEngine(scn.problem, index, heuristic)
        self.state = self.engine.initial_state()
        self.neighbors = _neighbors(fault, index, n)
        faults = FaultConfig(**{f: fault.get(k, 0.0) for k, f in _FAULT_FIELDS.items()})
        self.injector = FaultInjector(faults, int(fault.get("seed", mission.seed)), stream=index)
        self.members = Membership(n, mission.dead_ms / 1000.0, since=now)
        for aid in tokens:
            if aid in scn.agent_index:
                self.members.set_token(scn.agent_index[aid], True, now)
        self.members.set_token(index, True, now)
        self.group: frozenset[int] | None = None
        self.departed: set[int] = set()
        self.heap: list[tuple[float, int, BidMessage, bytes]] = []
        self.heap_bytes = 0
        self.seq = itertools.count()
        self.last_delivered: dict[int, bytes] = {}
        self.nb_digest: dict[int, tuple[str, float]] = {}
        self.t0 = self.last_change = self.last_tick = self.last_bid_at = now
        self.dirty = True
        self.next_bid = self.next_status = self.hold_until = now
        self.last_report: tuple | None = None
        self.settled = False

    def apply(self, ev: Event) -> None:
        """Apply one scheduled event: a partition, a heal, or new fault-injection settings."""
        if ev.kind == "partition":
            self.group = next(g for g in ev.groups if self.index in g)
        elif ev.kind == "heal":
            self.group = None
        else:
            self.injector.config = replace(self.injector.config, **{_FAULT_FIELDS[k]: v for k, v in ev.net})

    def stalled(self, now: float) -> None:
        """This agent sent no heartbeat for longer than the others' timeout: they have released it.
        Drop its claims, forget what was in flight, and re-bid after one period, from the view
        its bids have refreshed meanwhile (the silence is measured afresh from then)."""
        self.state = self.engine.release_own(self.state)
        self.heap.clear()
        self.heap_bytes = 0
        self.last_delivered.clear()
        self.dirty, self.last_change = True, now
        self.hold_until = self.last_bid_at = now + self.mission.period_ms / 1000.0

    def check_stamps(self, msg: BidMessage, now: float, clock_ms: int) -> tuple[BidMessage, StampCheck]:
        """The stamp bound on a bid of its authenticated sender (:class:`~..core.stamps.StampGuard`):
        the sender's own stamp is heard, the others checked; the bid to deliver (stamps past the
        adopt bound clamped) and the check (a culprit means: refuse the bid whole)."""
        self.stamps.hear(msg.sender, int(msg.s[msg.sender]), now)
        res = self.stamps.check(msg.sender, msg.s, now, int(self.state.s[self.index]), clock_ms)
        return (msg if res.s is msg.s else replace(msg, s=res.s)), res

    def hears(self, k: int) -> bool:
        """Whether agent k is on this side of the current partition."""
        return self.group is None or k in self.group

    def enqueue(self, msg: BidMessage, payload: bytes, now: float, counters: Counter[str]) -> None:
        """Pass a received bid through the fault injector into the delivery heap (bounded in bytes)."""
        for delay in self.injector.deliveries():
            if self.heap_bytes + len(payload) > MAX_HEAP_BYTES:
                counters["overflow"] += 1
                continue
            self.heap_bytes += len(payload)
            heapq.heappush(self.heap, (now + delay / 1000.0, next(self.seq), msg, payload))

    def gather_wait(self) -> float:
        """How long (s) the oldest due bid may wait for others: none for a first step or after a
        release or a stall (``dirty``), else :data:`GATHER_PERIODS` of a period."""
        if self.dirty or not self.state.steps:
            return 0.0
        return GATHER_PERIODS * self.mission.period_ms / 1000.0

    def gather_until(self, now: float) -> float:
        """When the due bids should be stepped on: ``now`` once enough senders are due (or
        nothing may wait), else when the oldest due bid has waited :meth:`gather_wait`
        (inf when nothing is due)."""
        if not self.heap or self.heap[0][0] > now:
            return math.inf
        wait = self.gather_wait()
        if not wait:
            return now
        senders = {msg.sender for at, _, msg, _ in self.heap if at <= now}
        if len(senders) >= GATHER_FRACTION * len(self.neighbors & self.members.live):
            return now
        return self.heap[0][0] + wait

    def due(self, now: float, counters: Counter[str]) -> list[BidMessage]:
        """Pop the deliveries that are due, skipping exact repeats of a sender's last delivery and
        messages that agree with this agent's own (y, z): those carry nothing but newer clock
        stamps, and skipping them lets a settled swarm fall silent; the next disagreeing message
        of that sender brings its whole clock vector anyway."""
        inbox: list[BidMessage] = []
        mine = digest(self.state) if self.state.steps else ""
        while self.heap and self.heap[0][0] <= now:
            _, _, msg, payload = heapq.heappop(self.heap)
            self.heap_bytes -= len(payload)
            if self.last_delivered.get(msg.sender) == payload:
                counters["repeats"] += 1
                continue
            self.last_delivered[msg.sender] = payload
            d = digest(msg)
            if self.nb_digest.get(msg.sender, ("",))[0] != d:
                self.nb_digest[msg.sender] = (d, now)
            if d == mine:
                counters["agreeing"] += 1
                continue
            inbox.append(msg)
        counters["delivered"] += len(inbox)
        return inbox

    def quiet_since(self) -> float:
        """When this agent's view last changed: its own state or a live neighbour's bids (inf
        while some live neighbour has not been heard yet)."""
        live_nb = {j for j in self.neighbors & self.members.live if self.hears(j)}
        changes = [self.nb_digest[j][1] for j in live_nb if j in self.nb_digest]
        if len(changes) < len(live_nb):
            return float("inf")
        return max([self.last_change, *changes])

    def next_deadline(self) -> float:
        """The earliest time something is due (a rebroadcast, a status, a delivery, settlement,
        a scheduled event)."""
        nxt = min(self.next_bid, self.next_status, self.t0 + self.schedule.next_at)
        if self.heap:
            nxt = min(nxt, self.heap[0][0] + self.gather_wait())
        if not self.settled:
            nxt = min(nxt, self.quiet_since() + self.mission.settle_ms / 1000.0)
        return min(nxt, self.hold_until) if self.dirty else nxt

    def status_counters(self, base: Counter[str]) -> dict[str, int]:
        """The counters a status carries: ``base`` (the loop's and the inbox's) and the fault
        injector's and engine's, clipped to the wire's ranges (the least-hit keyed counters
        dropped first, so a status stays decodable)."""
        c = Counter(base)
        c["dropped"] = self.injector.dropped
        c["duplicated"] = self.injector.duplicated
        c["heuristic_mismatches"] = self.state.heuristic_mismatches
        keyed = sorted((k for k in c if "/" in k), key=lambda k: c[k])
        for k in keyed[: max(0, len(c) - MAX_COUNTERS)]:
            del c[k]
        return {k: min(int(v), MAX_COUNTER) for k, v in c.items()}
