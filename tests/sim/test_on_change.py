"""The on-change rules of the session (docs/protocol.md, lifecycle step 5): a full bid on change
or while a neighbour's digest differs, at most once a period; a settled swarm sends none; beats
are heartbeats and carry the digest that repairs a lost bid."""

from __future__ import annotations

import math
from dataclasses import replace

from aicbba_daemon.core.cbba import CbbaEngine
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.stamps import StampGuard
from aicbba_daemon.session.rules import Rules, Timing, beat_interval
from aicbba_daemon.session.session import AgentSession

TIMING = Timing(period_s=0.1, dead_s=1.0, settle_s=0.3, beat_s=beat_interval(1.0))


def _swarm(on_change: bool, n: int = 3, m: int = 8, seed: int = 2):
    scn = generate("uniform", n, m, seed=seed)
    return [
        AgentSession(
            CbbaEngine(scn.problem, i, "H2"),
            timing=TIMING,
            rules=Rules(on_change=on_change),
            tokens=range(n),
            stamps=StampGuard(n, i),
        )
        for i in range(n)
    ]


def _run(sessions, t0: float, t1: float, dt: float = 0.01) -> int:
    """Every session steps on what the others sent, beats every ``beat_s`` and sends its bid when
    due; the number of bids sent."""
    sent, t, inflight = 0, t0, []
    while t < t1:
        for s in sessions:
            s.sweep(t)
            inbox = [m for m in inflight if m.sender != s.index and s.accept(m, m, t) is None]
            for m in inflight:
                if m.sender != s.index:
                    s.beat(m.sender, t)
            if s.wants_step(bool(inbox), t):
                s.step(inbox, int(t * 1000), t)
        inflight = []
        for s in sessions:
            if t >= s.last_bid_at + TIMING.beat_s:  # its beat: heard by all, its own heartbeat
                s.beat_sent(t)
                for o in sessions:
                    if o is not s:
                        o.heard_beat(s.index, s.own_digest(), int(s.state.s[s.index]), t)
            if s.bid_due(t):
                inflight.append(s.message())
                s.sent(t)
                sent += 1
        t = round(t + dt, 6)
    return sent


def _agreed(sessions) -> bool:
    return len({s.own_digest() for s in sessions}) == 1


def test_a_settled_swarm_sends_no_bid_on_change_and_one_per_period_without():
    quiet, chatty = _swarm(True), _swarm(False)
    _run(quiet, 0.0, 1.0)
    _run(chatty, 0.0, 1.0)
    assert _agreed(quiet) and _agreed(chatty)
    assert [s.own_digest() for s in quiet] == [s.own_digest() for s in chatty]  # same agreement
    assert _run(quiet, 1.0, 3.0) == 0  # agreed: nothing to send for two seconds
    assert _run(chatty, 1.0, 3.0) >= 3 * 19  # every agent every period
    assert all(s.next_bid == math.inf and not s.disagrees() for s in quiet)


def test_a_differing_digest_makes_the_bid_due_one_period_after_the_last_and_no_sooner():
    sessions = _swarm(True)
    _run(sessions, 0.0, 1.0)
    a = sessions[0]
    assert a.members.live == {0, 1, 2}
    last = a.last_full
    assert not a.bid_due(1.0)
    said = int(sessions[1].state.s[1])
    a.heard_beat(1, "0123456789abcdef", said + 1, 1.0)  # agent 1's beat says another state
    assert a.disagrees()
    assert a.bid_due(max(1.0, last + TIMING.period_s))
    a.sent(1.0)
    assert not a.bid_due(1.05) and a.bid_due(1.1)  # at most once a period while it lasts
    assert a.next_deadline(math.inf) <= 1.1 + 1e-9
    a.heard_beat(1, a.own_digest(), said + 2, 1.1)  # agent 1 caught up: quiet again
    assert not a.disagrees() and not a.bid_due(5.0)


def test_a_lost_bid_is_repaired_by_the_beat_digest():
    """Agent 0 changes (a release) and its bid to agent 1 is lost: agent 1's beat carries its old
    digest, agent 0 sees the difference and sends again, and the two agree."""
    sessions = _swarm(True)
    _run(sessions, 0.0, 1.0)
    a, b = sessions[0], sessions[1]
    assert a.members.live == b.members.live == {0, 1, 2}
    a.release(2, 1.0)  # agent 2 departed at agent 0 only: its tasks are re-auctioned by 0
    a.step([], 1000, 1.0)
    a.sent(1.0)  # ... and this bid is lost
    assert a.own_digest() != b.own_digest()
    b.heard_beat(0, a.own_digest(), int(a.state.s[0]), 1.05)  # b hears 0's beat: b disagrees
    a.heard_beat(1, b.own_digest(), int(b.state.s[1]), 1.05)  # a hears b's beat: a disagrees
    assert a.disagrees() and b.disagrees()
    assert a.bid_due(1.1)
    msg = a.message()
    assert b.accept(msg, msg, 1.1) is None
    b.step([msg], 1100, 1.1)
    back = b.message()
    a.accept(back, back, 1.12)
    a.step([back], 1120, 1.12)
    assert a.own_digest() == b.own_digest()


def test_a_beat_is_a_heartbeat_and_its_stamp_is_heard_only_once_the_sender_stepped():
    sessions = _swarm(True)
    a = sessions[0]
    a.heard_beat(1, "0" * 16, 0, 0.5)
    assert a.members.heard[1] == 0.5  # heard, with the first-word grace until its first bid
    assert not a.members.spoke[1]
    assert a.stamps is not None and a.stamps.heard[1] == -1  # 0: nothing said on its clock yet
    a.heard_beat(1, "0" * 16, 123_456, 0.6)
    assert a.stamps.heard[1] == 123_456
    a.beat_sent(0.9)
    assert a.last_bid_at == 0.9  # its own beats are its heartbeat (the stall rule)


def test_a_digest_said_before_the_newest_one_heard_is_old_news():
    """A delayed bid overtaken by its sender's later beat: its older digest neither counts as a
    change (settling) nor as a disagreement."""
    sessions = _swarm(True)
    _run(sessions, 0.0, 1.0)
    a, b = sessions[0], sessions[1]
    said = int(b.state.s[1])
    old = b.message()
    a.heard_beat(1, a.own_digest(), said + 5, 1.0)  # b's newest word: it agrees
    version = a._nb_version
    a.accept(replace(old, y=old.y + 1.0), object(), 1.01)  # an older bid of b, another state
    assert a._nb_version == version and not a.disagrees()
    a.heard_beat(1, "0" * 16, said + 6, 1.02)  # a newer word is news
    assert a._nb_version == version + 1 and a.disagrees()
