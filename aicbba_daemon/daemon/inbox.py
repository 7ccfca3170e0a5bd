"""The bounded input of one agent daemon: what transport callbacks store, and nothing more.

Callbacks run on transport threads and only store here; the daemon's loop takes. Everything is
bounded whatever arrives:

* bids: one slot per sender of the current mission, keeping the newest payload (a newer bid
  carries everything an older one did), and one for the full state a delta replaced unread (the
  delta is read against it: ``transport/deltas.py``); a payload larger than any valid bid of the
  mission is refused (``oversize``) and a per-sender token bucket caps the rate
  (``rate_limited_bid``), both before anything is stored or decoded; bids on keys of agents
  outside the mission are counted (``early`` while a mission waits in the queue,
  ``stale_mission`` for agents of the previous mission, else ``invalid_bid``), not stored;
* missions and assignments: a queue of :data:`MAX_EVENTS` each (the oldest is dropped, ``overflow``;
  a payload already queued is not queued again), and :data:`WAITING` before it in the transport;
* liveliness changes: per agent id the last two states (a vanish and reappear between two ticks
  is kept), at most :data:`MAX_TOKEN_KEYS` ids pending.

Every payload must start with a msgpack map header (one byte, checked before anything else is
spent on it): noise is counted as invalid without taking a slot, a token or a queue place.

Counters are kept per kind and per (kind, key) (``"rate_limited_bid/a1"``), so a status can say
which key is attacked; at most :data:`MAX_KEYED` keyed counters, the rest under ``kind/*``.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable

from ..transport.beats import MAX_ASK_BYTES, MAX_BEAT_BYTES
from ..transport.deltas import is_delta
from ..transport.joins import MAX_JOIN_BYTES
from ..transport.keys import SwarmKeys
from ..transport.wire import MAX_ASSIGNMENT_BYTES, MAX_MESSAGE_BYTES, MAX_MISSION_BYTES, payload_size
from .buckets import TokenBuckets

MAX_EVENTS = 4
WAITING = 4 * MAX_EVENTS  # samples of one event key waiting in the transport (the oldest dropped there)
MAX_TOKEN_KEYS = 4096
MAX_KEYED = 32
#: Bytes of early bids and beats an agent keeps for missions it has not read yet.
MAX_EARLY_BYTES = 4 * 1024 * 1024
#: Per sender: a legitimate agent broadcasts on a state change, and at most once a period otherwise.
BID_RATE_PER_S = 200.0
BID_BURST = 100.0
#: Counters that say something is wrong (their sum is reported as ``invalid``).
INVALID_KINDS = (
    "invalid_bid",
    "invalid_beat",
    "invalid_ask",
    "invalid_mission",
    "invalid_assignment",
    "forged_sender",
    "forged_stamp",
    "oversize",
)
#: Per sender: an agent beats four times per heartbeat timeout (at most 40/s at the smallest).
BEAT_RATE_PER_S = 50.0
BEAT_BURST = 20.0
#: How many of its own last bids a daemon remembers (their echoes are not a twin's).
SENT_REMEMBERED = 64
Snapshot = tuple[Counter, Counter]  # (counts, keyed counts) at one instant


def _chunk(key: str) -> str:
    return SwarmKeys.last_chunk(key)[:128]


def _map_header(payload: bytes) -> bool:
    """Whether a payload starts like a msgpack map (every message does): one byte, no decoding."""
    b = payload[0] if len(payload) else -1
    return 0x80 <= b <= 0x8F or b in (0xDE, 0xDF)


class Inbox:
    """Bounded input of the daemon of agent ``own`` (thread-safe)."""

    def __init__(
        self,
        own: str,
        clock: Callable[[], float] = time.monotonic,
        *,
        bid_rate: float = BID_RATE_PER_S,
        bid_burst: float = BID_BURST,
    ) -> None:
        self.own, self.clock = own, clock
        self.bid_rate, self.bid_burst = bid_rate, bid_burst
        self.lock = threading.Lock()
        self.ready = threading.Event()
        self.senders: frozenset[str] = frozenset()
        self.reading = False  # missions were taken and are being read (see :meth:`read`)
        self.previous: frozenset[str] = frozenset()
        self.bid_cap = self.previous_cap = MAX_MESSAGE_BYTES
        self.bids: dict[str, bytes] = {}
        self.fulls: dict[str, bytes] = {}  # a full bid a delta replaced in ``bids`` before it was read
        self.buckets = TokenBuckets(bid_rate, bid_burst)
        self.beats: dict[str, tuple[bytes, float]] = {}  # the newest beat per sender, and when it arrived
        self.beat_buckets = TokenBuckets(BEAT_RATE_PER_S, BEAT_BURST)
        # progress: its robot's; join: newcomers' descriptions (both JSON: docs/live.md)
        kinds = ("mission", "assignment", "ask", "progress", "join")
        self.events: dict[str, deque[tuple[str, bytes, Snapshot]]] = {kind: deque() for kind in kinds}
        self.tokens: dict[str, list[bool]] = {}
        self.counts: Counter[str] = Counter()
        self.keyed: Counter[str] = Counter()
        self.sent: dict[bytes, None] = {}  # the last bids this daemon put on its own key
        self.oversize_held: list[tuple[float, str]] = []  # (when, sender) of bids over the cap, not judged yet
        self.own_slot: bytes | None = None  # the newest payload on our own key that we did not put

    # ------------------------------------------------------------------ counting
    def _count(self, kind: str, chunk: str | None = None) -> None:
        self.counts[kind] += 1
        if chunk is not None:
            name = f"{kind}/{chunk}"
            if name not in self.keyed and len(self.keyed) >= MAX_KEYED:
                name = f"{kind}/*"
            self.keyed[name] += 1

    def count(self, kind: str, key: str | None = None) -> None:
        """Count one message of ``kind`` (per key too when ``key`` is given)."""
        with self.lock:
            self._count(kind, None if key is None else _chunk(key))

    def take_own(self) -> bytes | None:
        """The newest payload on this daemon's own bid key that it did not put (None: none since)."""
        with self.lock:
            payload, self.own_slot = self.own_slot, None
        return payload

    def count_n(self, kind: str, n: int) -> None:
        """Count ``n`` messages of ``kind`` (not per key)."""
        with self.lock:
            self.counts[kind] += n

    def counters(self) -> dict[str, int]:
        """The counters so far, keyed ones included, and ``invalid``: the sum of :data:`INVALID_KINDS`."""
        with self.lock:
            out = {**self.counts, **self.keyed}
        out["invalid"] = sum(out.get(k, 0) for k in INVALID_KINDS)
        return out

    # ------------------------------------------------------------------ mission
    def set_mission(self, senders: frozenset[str], bid_cap: int, base: Snapshot | None = None) -> None:
        """A new mission: accept bids of ``senders`` up to ``bid_cap`` bytes; the counters restart
        from ``base``, the counts when the mission's message was stored (what arrived since, while
        it waited in the queue, belongs to the new mission), or from zero. Stored bids stay: a
        bid of the new mission that came early is read, one of the old counted as stale."""
        with self.lock:
            self.previous, self.senders = self.senders, frozenset(senders) - {self.own}
            self.previous_cap, self.bid_cap = self.bid_cap, min(bid_cap, MAX_MESSAGE_BYTES)
            if base is None:
                self.counts, self.keyed = Counter(), Counter()
            else:
                self.counts, self.keyed = self.counts - base[0], self.keyed - base[1]
            self.buckets.keep(self.senders)
            self.beat_buckets.keep(self.senders)
            if self.oversize_held:  # a bigger new mission's first bids overtook it: early
                self.counts["early"] += len(self.oversize_held)
                self.oversize_held = []

    def sending(self, payload: bytes) -> None:
        """This daemon is about to put ``payload`` on its own bid key (so its echo is not a twin's)."""
        with self.lock:
            self.sent[payload] = None
            while len(self.sent) > SENT_REMEMBERED:
                del self.sent[next(iter(self.sent))]

    # ------------------------------------------------------------------ callbacks
    def on_bid(self, key: str, payload: bytes) -> None:
        """A bid arrived on ``key``: refuse, count or store it (the newest per sender)."""
        aid = _chunk(key)
        if aid == self.own:  # our own bids come back; another's on our key may be a twin daemon's
            with self.lock:
                if payload not in self.sent and payload_size(payload) <= self.bid_cap:
                    self.own_slot = payload  # the loop decodes it (see AgentDaemon.tick)
            return
        size = payload_size(payload)
        now = self.clock()
        with self.lock:
            if aid not in self.senders:
                if self.events["mission"] or self.reading:  # likely a bid of a mission not read yet
                    self.counts["early"] += 1
                else:
                    self._count("stale_mission" if aid in self.previous else "invalid_bid", aid)
                return
            if size < 0 or size > self.bid_cap:  # a late bid of a bigger previous mission is stale, not oversize
                late = aid in self.previous and 0 <= size <= self.previous_cap
                if late:
                    self._count("stale_mission", aid)
                elif 0 <= size <= MAX_MESSAGE_BYTES and len(self.oversize_held) < MAX_KEYED * 64:
                    self.oversize_held.append((now, aid))  # maybe a bigger next mission's: see take_oversize
                else:
                    self._count("oversize", aid)
                return
            if not _map_header(payload):  # most noise fails here, before it can take a slot or a token
                self._count("invalid_bid", aid)
                return
            if not self.buckets.take(aid, now):
                self._count("rate_limited_bid", aid)
                return
            old = self.bids.get(aid)
            if old is not None and is_delta(payload) and not is_delta(old):
                self.fulls[aid] = old  # the base of the deltas after it: kept, read first
            elif old is not None:
                self.counts["superseded"] += 1
                if not is_delta(payload):
                    self.fulls.pop(aid, None)
            self.bids[aid] = payload
        self.ready.set()

    def on_beat(self, key: str, payload: bytes) -> None:
        """A beat arrived on ``key``: refuse, count or store it (the newest per sender, stamped with
        its arrival: a loop that reads it late still judges the sender's liveness by it)."""
        aid = _chunk(key)
        if aid == self.own:
            return
        size = payload_size(payload)
        now = self.clock()
        with self.lock:
            if aid not in self.senders:
                if self.events["mission"] or self.reading:
                    self.counts["early"] += 1
                else:
                    self._count("stale_mission" if aid in self.previous else "invalid_beat", aid)
                return
            if size < 0 or size > MAX_BEAT_BYTES:
                self._count("oversize", aid)
                return
            if not _map_header(payload):
                self._count("invalid_beat", aid)
                return
            if not self.beat_buckets.take(aid, now):
                self._count("rate_limited_beat", aid)
                return
            self.beats[aid] = (payload, now)

    def take_beats(self) -> list[tuple[str, bytes, float]]:
        """The stored beats ``(agent id, payload, arrival time)``, one per sender."""
        with self.lock:
            items, self.beats = self.beats, {}
        return [(aid, payload, at) for aid, (payload, at) in items.items()]

    def on_event(self, kind: str) -> Callable[[str, bytes], None]:
        """The callback of the ``mission``, ``assignment``, ``ask``, ``progress`` or ``join`` key."""
        cap = {"mission": MAX_MISSION_BYTES, "assignment": MAX_ASSIGNMENT_BYTES, "join": MAX_JOIN_BYTES}.get(
            kind, MAX_ASK_BYTES
        )

        def store(key: str, payload: bytes) -> None:
            size = payload_size(payload)
            queue = self.events[kind]
            with self.lock:
                if size < 0 or size > cap:
                    self._count("oversize", kind)
                    return
                if not (payload[:1] == b"{" if kind in ("progress", "join") else _map_header(payload)):
                    self._count(f"invalid_{kind}", kind)
                    return
                if any(p == payload for _, p, _ in queue):
                    return  # the same message again (a re-publication): once is enough
                if len(queue) >= MAX_EVENTS:
                    queue.popleft()
                    self.counts["overflow"] += 1
                queue.append((key, payload, (Counter(self.counts), Counter(self.keyed))))
            self.ready.set()

        return store

    def on_token(self, key: str, alive: bool) -> None:
        """A liveliness token appeared or vanished."""
        aid = _chunk(key)
        with self.lock:
            seq = self.tokens.get(aid)
            if seq is None:
                if len(self.tokens) >= MAX_TOKEN_KEYS:
                    self.counts["overflow"] += 1
                    return
                self.tokens[aid] = [alive]
            elif seq[-1] != alive:
                self.tokens[aid] = [seq[-1], alive]
        self.ready.set()

    # ------------------------------------------------------------------ the loop's side
    def wait(self, timeout: float) -> None:
        """Wait until something was stored (at most ``timeout`` seconds), then re-arm."""
        self.ready.wait(max(0.0, timeout))
        self.ready.clear()

    def take_events(self, limit: int = 2 * MAX_EVENTS) -> list[tuple[str, str, bytes, Snapshot]]:
        """At most ``limit`` queued ``(kind, key, payload, counts when stored)``: missions first,
        each kind oldest first (the rest wait)."""
        out: list[tuple[str, str, bytes, Snapshot]] = []
        with self.lock:
            for kind in ("mission", "assignment", "ask", "progress", "join"):
                queue = self.events[kind]
                while queue and len(out) < limit:
                    out.append((kind, *queue.popleft()))
            self.reading = any(kind == "mission" for kind, *_ in out)
            more = any(self.events.values())
        if more:
            self.ready.set()
        return out

    def take_tokens(self) -> list[tuple[str, bool]]:
        """The pending liveliness changes ``(agent id, alive)``, in order per id."""
        with self.lock:
            items, self.tokens = self.tokens, {}
        return [(aid, alive) for aid, seq in items.items() for alive in seq]

    def read(self) -> None:
        """The missions taken by :meth:`take_events` have been read (accepted or refused)."""
        with self.lock:
            self.reading = False

    def judge_oversize(self) -> None:
        """Bids over the mission's cap held for :data:`FOREIGN_GRACE_S` with no new mission since
        (which would have made them early, see :meth:`set_mission`): counted ``oversize``."""
        if not self.oversize_held:
            return
        now = self.clock()
        with self.lock:
            old = [aid for t, aid in self.oversize_held if now - t >= FOREIGN_GRACE_S]
            self.oversize_held = [(t, aid) for t, aid in self.oversize_held if now - t < FOREIGN_GRACE_S]
            for aid in old:
                self._count("oversize", aid)

    def take_bids(self, limit: int) -> list[tuple[str, bytes]]:
        """At most ``limit`` stored bids ``(agent id, payload)``, the longest-waiting senders first."""
        with self.lock:
            out = []
            for aid in list(self.bids)[:limit]:
                if aid in self.fulls:
                    out.append((aid, self.fulls.pop(aid)))
                out.append((aid, self.bids.pop(aid)))
            more = bool(self.bids)
        if more:
            self.ready.set()
        return out


#: How long a message of an unknown mission waits for that mission before it counts as foreign.
FOREIGN_GRACE_S = 2.0
MAX_UNKNOWN_MISSIONS = 16


class UnknownMissions:
    """Well-formed messages of missions not read yet, held for :data:`FOREIGN_GRACE_S`: a new
    mission's first bids can overtake the mission itself (they were only early), anything else
    is a stranger's (``foreign_mission``). Keys are counted per message (thread: the loop's).

    The newest bid and beat per key of each held mission are kept too (at most
    :data:`MAX_EARLY_BYTES` in all), and handed back when that mission is read: an agent that takes
    a live mission's child a moment after its neighbours hears what they said in that moment.
    """

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self.held: dict[str, tuple[float, list[str]]] = {}
        self.early: dict[str, dict[tuple[str, str], bytes]] = {}
        self.early_bytes = 0

    def hold(self, mission_id: str, key: str, kind: str = "", payload: bytes = b"") -> None:
        entry = self.held.get(mission_id)
        if entry is None:
            if len(self.held) >= MAX_UNKNOWN_MISSIONS:
                mission_id = "*"  # too many strangers: one bucket, counted foreign at its expiry
                entry = self.held.get(mission_id)
            if entry is None:
                entry = self.held[mission_id] = (self.clock(), [])
        if len(entry[1]) < MAX_KEYED * 64:
            entry[1].append(key)
        if kind in ("bid", "beat") and mission_id != "*":
            kept = self.early.setdefault(mission_id, {})
            old = kept.get((kind, key), b"")
            if self.early_bytes - len(old) + len(payload) <= MAX_EARLY_BYTES:
                kept[(kind, key)] = payload
                self.early_bytes += len(payload) - len(old)

    def arrived(self, mission_id: str) -> tuple[int, list[tuple[str, str, bytes]]]:
        """That mission was read: how many of its messages were held (they were early), and the
        newest bid and beat per key among them (kind, key, payload), to be handled now."""
        entry = self.held.pop(mission_id, None)
        kept = self.early.pop(mission_id, {})
        self.early_bytes -= sum(len(p) for p in kept.values())
        replay = [(kind, key, p) for (kind, key), p in kept.items()]
        return (0 if entry is None else len(entry[1])), replay

    def expired(self) -> list[str]:
        """The keys of held messages whose mission did not come within the grace: foreign."""
        if not self.held:
            return []
        now = self.clock()
        gone = [m for m, (t, _) in self.held.items() if now - t >= FOREIGN_GRACE_S]
        for m in gone:
            self.early_bytes -= sum(len(p) for p in self.early.pop(m, {}).values())
        return [key for m in gone for key in self.held.pop(m)[1]]
