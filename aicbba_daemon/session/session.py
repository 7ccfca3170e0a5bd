"""One agent's decisions in one mission, pure (docs/protocol.md, "Lifecycle of an agent").

An :class:`AgentSession` holds what one agent decides and nothing else: its engine state, the
agents it released and has not heard from since (``departed``: their clock entries are
tombstoned by ``CbbaEngine.release_agent``), the last delivery of each sender, when its view
last changed, liveness (:class:`~.membership.Membership`), stall detection, gathering and
settling. It takes bids, liveliness tokens, heartbeats and the time in (``now``: seconds on the
agent's own clock; ``stamp``: the engine's integer clock), and gives the message to send, when
to send it, the live set and whether it settled. No I/O, no threads, no clock reads: the daemon
(``daemon/agent.py``) puts transport, wall clock, inbox bounds and liveliness tokens around it;
the simulator (``sim/simulator.py``) drives the same sessions in synchronous rounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.cbba import DONE_BID, AgentState, BidMessage, CbbaEngine, changed, digest
from ..core.stamps import StampCheck, StampGuard
from . import gather
from .carry import inherit
from .hold import starts_held_until
from .membership import Membership
from .progress import learn_done, lose_locks, rebuild_engine
from .rules import Rules, Timing


@dataclass
class Swept:
    """What one :meth:`AgentSession.sweep` found: the agents released (with why), the agents
    that joined, this agent's own silence when it found itself stalled (else None), and whether it
    became a new incarnation (:meth:`AgentSession.reincarnate`)."""

    departed: list[tuple[int, str]] = field(default_factory=list)
    joined: list[int] = field(default_factory=list)
    stalled_s: float | None = None
    reincarnated: bool = False  # it was cut off from most of the swarm and hears it again


class AgentSession:
    """Agent ``engine.index``'s part in one mission, observed from ``now`` on.

    ``neighbors``: the agents it may hear (all others when None); ``tokens``: agents whose
    liveliness token is already present; ``group`` (set by the caller): the agents on this side
    of a partition (None: no partition); ``stamps``: the stamp bound a bid of an authenticated
    sender must keep (:meth:`admit`; None, as in the simulator: every bid is admitted as it is).
    """

    def __init__(
        self,
        engine: CbbaEngine,
        *,
        now: float = 0.0,
        timing: Timing = Timing(),
        rules: Rules = Rules(),
        neighbors: Iterable[int] | None = None,
        tokens: Iterable[int] = (),
        stamps: StampGuard | None = None,
    ) -> None:
        n, i = engine.problem.n_agents, engine.index
        self.engine, self.index, self.timing, self.rules = engine, i, timing, rules
        self.stamps = stamps
        self.state: AgentState = engine.initial_state()
        self.neighbors = set(range(n)) - {i} if neighbors is None else set(neighbors)
        self.members = Membership(n, timing.dead_s, since=now)
        for k in tokens:
            self.members.set_token(k, True, now)
        self.members.set_token(i, True, now)
        self.group: frozenset[int] | None = None
        self.departed: set[int] = set()
        self.taking: dict[int, float] = {}  # departed agents whose locks stay until then (takeover)
        self.locked: set[int] = set()  # tasks its robot executes (``progress.py``)
        self.excluded: set[int] = set()  # tasks its robot failed: never bid on again in this mission
        self.done: set[int] = set()  # tasks its robot finished (reward banked)
        self.problem = engine.problem  # the mission's; the engine's is as its robot reported itself
        self.reported: tuple[tuple[float, ...], float] | None = None  # its robot's position and energy left
        self.last_delivered: dict[int, object] = {}
        self.nb_digest: dict[int, tuple[str, float]] = {}
        self.nb_stamp: dict[int, int] = {}  # the own stamp of what each neighbour last said its digest with
        self.last_change = self.last_tick = self.last_bid_at = now
        self.next_bid = self.hold_until = now
        self.last_full = -math.inf  # when the full bid was last sent
        self.dirty = True  # the view changed outside a step: step even on an empty inbox, at once
        self.settled = False
        self.incarnation = 0  # how many times it came back as a new incarnation
        self._mine: tuple[AgentState | None, str] = (None, "")
        self._nb_version = 0  # bumped when a neighbour's digest changes (keys :meth:`disagrees`'s cache)
        self._disagree: tuple[object, object, bool] = (None, None, False)

    # ------------------------------------------------------------------ admission
    def admit(self, msg: BidMessage, now: float, clock_ms: int) -> tuple[BidMessage, StampCheck | None]:
        """The stamp bound on a bid of its authenticated sender (:class:`~..core.stamps.StampGuard`,
        docs/protocol.md): the sender's own stamp is heard, the others checked. Returns the bid to
        deliver (stamps past the adopt bound clamped) and the check (a culprit means: refuse the
        bid whole); without a guard, the bid as it is and None."""
        if self.stamps is None:
            return msg, None
        self.stamps.hear(msg.sender, int(msg.s[msg.sender]), now)
        res = self.stamps.check(msg.sender, msg.s, now, int(self.state.s[self.index]), clock_ms)
        return (msg if res.s is msg.s else replace(msg, s=res.s)), res

    # ------------------------------------------------------------------ membership
    def hears(self, k: int) -> bool:
        """Whether agent k is on this side of the current partition."""
        return self.group is None or k in self.group

    def token(self, k: int, alive: bool, now: float) -> None:
        """Agent k's liveliness token appeared or vanished."""
        self.members.set_token(k, alive, now)

    def beat(self, k: int, now: float) -> None:
        """Agent k was heard (any bid of it, even one skipped undecoded)."""
        self.members.beat(k, now)

    def heard_beat(self, k: int, dig: str, stamp: int, now: float) -> None:
        """Agent k's beat arrived at ``now``: its heartbeat, its own newest stamp (the stamp bound
        hears it), and, from a neighbour, its digest (a difference makes the full bid due)."""
        self.members.beat(k, now, full=False)
        if self.stamps is not None and stamp > 0:  # 0: no step yet, nothing said on its clock
            self.stamps.hear(k, stamp, now)
        if k in self.neighbors:
            self._heard(k, dig, now, stamp)

    def beat_sent(self, at: float) -> None:
        """A beat of this agent went out at ``at``: its heartbeat (its own silence is measured from it)."""
        self.last_bid_at = max(self.last_bid_at, at)

    def release(self, k: int, now: float) -> None:
        """Agent k departed: free its tasks (its executing ones after the takeover delay), tombstone
        its clock, mask it until it is heard again, and forget its last delivery (it is heard
        afresh if it comes back)."""
        later = self.timing.takeover_s > 0
        self.state = self.engine.release_agent(self.state, k, keep_locks=later)
        if later:
            self.taking[k] = now + self.timing.takeover_s
        self.departed.add(k)
        self._forget_digest(k)
        self.last_delivered.pop(k, None)
        self.dirty, self.last_change = True, now

    def join(self, agents: Iterable[int]) -> None:
        """These agents are back (their token and heartbeat, or a scheduled rejoin): unmask them."""
        for k in agents:
            self.departed.discard(k)
            self.taking.pop(k, None)

    def stall(self, now: float) -> None:
        """This agent sent no heartbeat for longer than the others' timeout: they have released it.
        Drop its claims, forget its last deliveries, and re-bid after one period, from the view
        its bids have refreshed meanwhile (the silence is measured afresh from then)."""
        if self.locked:  # the others have taken its executing tasks over too: a new incarnation
            self.locked.clear()
            rebuild_engine(self)
        self.state = self.engine.release_own(self.state)
        self.last_delivered.clear()
        self.dirty, self.last_change = True, now
        self.hold_until = self.last_bid_at = now + self.timing.period_s

    def reincarnate(self, now: float) -> None:
        """It was cut off from most of the swarm (:attr:`~.membership.Membership.cut_off`: a relay
        router between it and them died, or it hung past zenoh's lease) and hears them again.
        They released it meanwhile (its executing tasks too, after the takeover delay), so it comes
        back as a new incarnation, as a stalled agent does: its claims of before count for nothing,
        its locks included, and it bids afresh after one period, from the view their greetings bring."""
        if self.locked:
            self.locked.clear()
            rebuild_engine(self)
        self.state = self.engine.release_own(self.state)
        self.last_delivered.clear()
        self.members.cut_off = False
        self.incarnation += 1
        self.dirty, self.last_change = True, now
        self.hold_until = now + self.timing.period_s

    def take_over(self, now: float) -> list[int]:
        """The departed agents whose takeover delay ran out by ``now``: their executing tasks are
        released too (auctioned at the next step); returns them."""
        due = [k for k, t in self.taking.items() if now >= t]
        for k in due:
            del self.taking[k]
            self.state = self.engine.release_agent(self.state, k)
            self.dirty, self.last_change = True, now
        return due

    def restart(self, departed: Iterable[int]) -> None:
        """A fresh life of this agent (a restarted host): initial state, ``departed`` masked."""
        self.state = self.engine.initial_state()
        self.departed, self.taking = set(departed), {}
        self.members.cut_off = False
        self.last_delivered.clear()
        self.nb_digest.clear()
        self.nb_stamp.clear()
        self._nb_version += 1
        self.dirty = True

    def inherit(
        self,
        parent: AgentSession,
        tasks: tuple[Sequence[str], Sequence[str]],
        policy: str,
        agents: tuple[Sequence[str], Sequence[str]] | None = None,
    ) -> None:
        """This session continues ``parent``'s in a child mission (docs/live.md): ``tasks`` and
        ``agents`` (when they changed: a newcomer joined) are the (parent's, child's) ids; see
        :func:`~.carry.inherit`. It steps at once."""
        inherit(self, parent, tasks, policy, agents)
        if self.locked or self.excluded or self.done or self.reported:
            rebuild_engine(self)
        self.dirty = True

    def sweep(self, now: float) -> Swept:
        """The liveness rules at ``now``: a stall of its own (a gap in its own ticks longer than
        half the timeout gives everyone a fresh grace; silence longer than the timeout drops its
        claims), then the departures (released) and joins (unmasked, greeted at once)."""
        dead_s, out = self.timing.dead_s, Swept()
        gap, self.last_tick = now - self.last_tick, now
        if gap > dead_s / 2:  # we were stalled, not the others: give them a fresh grace
            self.members.grace(now)
        if now - self.last_bid_at > dead_s:  # silent longer than the others' heartbeat timeout
            out.stalled_s = now - self.last_bid_at
            self.stall(now)
        self.members.beat(self.index, now)
        departed, out.joined = self.members.sweep(now)
        for k in departed:
            if k != self.index:
                self.release(k, now)
                silent = now - self.members.heard[k]
                out.departed.append((k, f"silent {silent:.1f} s" if self.members.token[k] else "token gone"))
        back = self.members.cut_off and any(k in self.departed for k in out.joined)
        self.join(out.joined)
        if back:
            self.reincarnate(now)
            out.reincarnated = True
        self.take_over(now)
        if out.joined and self.state.steps:
            self.next_bid = self.last_change = now  # greet newcomers with our state at once
        return out

    # ------------------------------------------------------------------ bids
    def repeat(self, k: int, key: object) -> bool:
        """Whether ``key`` (a payload) repeats agent k's last delivery (skipped undecoded)."""
        return self.rules.skip_repeats and self.last_delivered.get(k) == key

    def accept(self, msg: BidMessage, key: object, now: float) -> str | None:
        """A delivery due now: None when the step reads it, else why it is skipped (``repeats``,
        ``agreeing``); either way a changed view of its sender counts as news for settling."""
        k = msg.sender
        if self.rules.skip_repeats:
            if self.last_delivered.get(k) == key:
                return "repeats"
            self.last_delivered[k] = key
        d = digest(msg)
        self._heard(k, d, now, int(msg.s[k]))
        if self.rules.skip_agreeing and self.state.steps and d == self._digest():
            return "agreeing"
        return None

    def _heard(self, k: int, d: str, now: float, stamp: int) -> None:
        """Neighbour k's digest is ``d`` (from its bid or its beat, said at k's own ``stamp``): a
        change is news for settling. A digest said before the newest one heard (a delayed bid
        overtaken by a later beat) is old news and changes nothing."""
        if stamp < self.nb_stamp.get(k, -1):
            return
        self.nb_stamp[k] = stamp
        if self.nb_digest.get(k, ("",))[0] != d:
            self.nb_digest[k] = (d, now)
            self._nb_version += 1

    def _forget_digest(self, k: int) -> None:
        self.nb_stamp.pop(k, None)
        if self.nb_digest.pop(k, None) is not None:
            self._nb_version += 1

    def _digest(self) -> str:
        if self._mine[0] is not self.state:
            self._mine = (self.state, digest(self.state))
        return self._mine[1]

    def own_digest(self) -> str:
        """The digest of this agent's (y, z) (what its status and beats carry)."""
        return self._digest()

    def disagrees(self) -> bool:
        """Whether a live neighbour on this side of a partition last said a digest other than this
        agent's own (after its first step): then it lacks something this agent knows, or the
        other way round, and the full bid is due again (``on_change``)."""
        key = (self._nb_version, self.group, len(self.members.live))
        if self._disagree[0] is self.state and self._disagree[1] == key:
            return self._disagree[2]
        mine, live = self._digest(), self.members.live
        out = bool(self.state.steps) and any(
            d != mine for j, (d, _) in self.nb_digest.items() if j in live and j not in self.departed and self.hears(j)
        )
        self._disagree = (self.state, key, out)
        return out

    def agrees(self) -> bool:
        """Whether every live neighbour on this side was heard and last said this agent's own
        digest (after its first step): a fixed point of the rules, without waiting a quiet time."""
        mine = self._digest()
        live = self.neighbors & self.members.live
        return bool(self.state.steps) and all(
            self.nb_digest.get(j, ("",))[0] == mine for j in live if j not in self.departed and self.hears(j)
        )

    def gather_wait(self) -> float:
        """How long (s) the oldest due bid may wait for others (:func:`.gather.gather_wait`)."""
        return gather.gather_wait(self.dirty or not self.state.steps, self.timing.period_s)

    def gather_until(self, oldest_due: float | None, due: Callable[[], Sequence[BidMessage]], now: float) -> float:
        """When the ``due`` bids should be stepped on (:func:`.gather.gather_until`)."""
        mine = self._digest() if self.rules.skip_agreeing and self.state.steps else None  # as accept skips
        live_nb = len(self.neighbors & self.members.live)
        return gather.gather_until(self.gather_wait(), oldest_due, due, live_nb, now, mine)

    def wants_step(self, has_inbox: bool, now: float) -> bool:
        """Whether to step now: something to read, or a view changed outside a step, and not held."""
        return (has_inbox or self.dirty) and now >= self.hold_until

    def step(self, inbox: Sequence[BidMessage], stamp: int, now: float) -> bool:
        """The engine's step on ``inbox`` at clock ``stamp``, the released agents masked; whether
        the winners, bids or bundle changed (see :meth:`adopt`)."""
        stepped = self.engine.step(self.state, inbox, stamp, frozenset(self.departed), frozenset(self.taking))
        return self.adopt(stepped[0], now)

    def adopt(self, new: AgentState, now: float) -> bool:
        """Take a stepped state; whether it changed the winners, bids or bundle. A change or a first
        step is news: the view's quiet time restarts and the state is broadcast at once."""
        moved = changed(self.state, new)
        if moved or not self.state.steps:
            self.last_change = self.next_bid = now
        self.state, self.dirty = new, False
        if self.locked and any(new.z[j] != self.index for j in self.locked):
            lose_locks(self)  # a later lock of another robot won (this one was a zombie's)
        mine = (new.z == self.index) & (new.y >= DONE_BID)
        if mine.any() and not self.done.issuperset(np.flatnonzero(mine).tolist()):
            learn_done(self, np.flatnonzero(mine).tolist())  # its earlier life finished them
        return moved

    def message(self) -> BidMessage:
        """The state as the message to broadcast."""
        return self.engine.message(self.state)

    def bid_due(self, now: float) -> bool:
        """Whether to broadcast now, unless held: news, or the period ran out (``on_change``: ran
        out while a neighbour disagrees, see :meth:`disagrees`)."""
        if now < self.hold_until:
            return False
        if now >= self.next_bid:
            return True
        return self.rules.on_change and now >= self.last_full + self.timing.period_s and self.disagrees()

    def resend(self, at: float) -> None:
        """A receiver asked for the full state: a bid is due at ``at`` at the latest."""
        self.next_bid = min(self.next_bid, at)

    def sent(self, now: float) -> None:
        """The state was broadcast at ``now``: the next one is due on news, or one period on
        (``on_change``: one period on only while a neighbour disagrees)."""
        self.next_bid = math.inf if self.rules.on_change else now + self.timing.period_s
        self.last_bid_at = self.last_full = now

    # ------------------------------------------------------------------ settling
    def quiet_since(self) -> float:
        """When this agent's view last changed: its own state or a live neighbour's bids (inf
        while some live neighbour has not been heard yet)."""
        live_nb = {j for j in self.neighbors & self.members.live if self.hears(j)}
        changes = [self.nb_digest[j][1] for j in live_nb if j in self.nb_digest]
        if len(changes) < len(live_nb):
            return math.inf
        return max([self.last_change, *changes])

    def settle(self, now: float) -> bool:
        """Whether the view has been quiet for the settle time (kept in :attr:`settled`)."""
        self.settled = now - self.quiet_since() >= self.timing.settle_s
        return self.settled

    def live(self) -> tuple[int, ...]:
        """The agents this one counts as alive, itself included, sorted."""
        return tuple(sorted(self.members.live | {self.index}))

    def starts_on_hold(self, now: float) -> bool:
        """Whether robots start no new task now (a silent agent may be cut off: ``hold.py``)."""
        return starts_held_until(self.members, self.index, self.timing.takeover_s) > now

    def next_deadline(self, other: float) -> float:
        """The earliest time something is due: a rebroadcast, settlement, or ``other`` (the
        caller's own: a status, a delivery, a scheduled event); no sooner than a hold."""
        nxt = min(self.next_bid, other)
        if self.rules.on_change and self.disagrees():
            nxt = min(nxt, self.last_full + self.timing.period_s)
        if not self.settled:
            nxt = min(nxt, self.quiet_since() + self.timing.settle_s)
        if (end := starts_held_until(self.members, self.index, self.timing.takeover_s)) > self.last_tick:
            nxt = min(nxt, end)  # the plans say when the hold ends
        return min(nxt, self.hold_until) if self.dirty else nxt
