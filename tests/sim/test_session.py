"""The pure agent session on its own: time passed in, no transport (``session/session.py``)."""

from __future__ import annotations

import math

import numpy as np

from aicbba_daemon.core.cbba import CbbaEngine
from aicbba_daemon.core.generate import generate
from aicbba_daemon.session.rules import Rules, Timing
from aicbba_daemon.session.session import AgentSession

TIMING = Timing(period_s=0.1, dead_s=1.0, settle_s=0.3)


def _swarm(n: int = 3, m: int = 8, seed: int = 2):
    scn = generate("uniform", n, m, seed=seed)
    engines = [CbbaEngine(scn.problem, i, "H2") for i in range(n)]
    return [AgentSession(e, timing=TIMING, tokens=range(n)) for e in engines]


def _exchange(sessions, now: float) -> None:
    msgs = [s.message() for s in sessions]
    for s in sessions:
        inbox = [m for m in msgs if m.sender != s.index and s.accept(m, m, now) is None]
        if s.wants_step(bool(inbox), now):
            s.step(inbox, int(now * 1000), now)


def test_a_silent_agent_is_released_with_a_tombstone_and_masked_until_it_joins_again():
    sessions = _swarm()
    a, b = sessions[0], sessions[1]
    for t in (0.0, 0.1, 0.2, 0.3):
        _exchange(sessions, t)
        for s in sessions:
            for k in range(3):
                s.beat(k, t)
    assert (a.state.z == 1).any(), "agent 1 holds something before it goes silent"
    stamp = int(a.state.s[1])
    for r in range(4, 14):  # agent 0 keeps bidding and hears agent 2; agent 1 is silent from 0.3 on
        a.sent(r / 10)
        a.beat(2, r / 10)
        assert a.sweep(r / 10).departed == []
    a.beat(2, 1.4)
    swept = a.sweep(1.4)  # agent 1 unheard for 1.1 s > dead_s, token present: silent
    assert [k for k, _ in swept.departed] == [1] and swept.departed[0][1].startswith("silent")
    assert a.departed == {1} and not (a.state.z == 1).any() and a.state.s[1] == stamp + 1 and a.dirty
    b_msg = b.message()
    assert a.accept(b_msg, b_msg, 1.4) is None
    a.step([b_msg], 1400, 1.4)
    assert not (a.state.z == 1).any(), "a claim of the departed agent does not come back"
    a.beat(1, 1.5)
    swept = a.sweep(1.5)
    assert swept.joined == [1] and a.departed == set() and a.next_bid == 1.5


def test_token_gone_releases_at_once_and_stall_drops_own_claims():
    sessions = _swarm()
    for t in (0.0, 0.1):
        _exchange(sessions, t)
        for s in sessions:
            s.sent(t)
    a = sessions[0]
    a.sweep(0.1)
    a.token(2, False, 0.15)
    assert a.sweep(0.15).departed == [(2, "token gone")]
    assert (a.state.z == 0).any()
    for r in range(2, 12):
        assert a.sweep(r / 10).stalled_s is None
    swept = a.sweep(1.2)  # its own last bid at 0.1: silent longer than dead_s
    assert swept.stalled_s is not None and math.isclose(swept.stalled_s, 1.1)
    assert a.state.path == () and not (a.state.z == 0).any() and math.isclose(a.hold_until, 1.3)
    assert a.last_bid_at == a.hold_until
    assert not a.wants_step(True, 1.25) and not a.bid_due(1.25) and a.wants_step(False, 1.3)


def test_repeats_and_agreeing_messages_are_skipped_but_refresh_settling():
    sessions = _swarm()
    for t in (0.0, 0.1, 0.2, 0.3):
        _exchange(sessions, t)
    a, b = sessions[0], sessions[1]
    assert np.array_equal(a.state.z, b.state.z)
    msg = b.message()
    assert a.accept(msg, b"payload", 0.4) == "agreeing"
    assert a.accept(msg, b"payload", 0.5) == "repeats"
    plain = AgentSession(a.engine, rules=Rules(skip_repeats=False, skip_agreeing=False))
    assert plain.accept(msg, b"payload", 0.0) is None and plain.accept(msg, b"payload", 0.0) is None
    for s in sessions:
        for k in range(3):
            s.beat(k, 0.4)
        s.sweep(0.4)
    assert not a.settle(0.4) and a.settle(0.4 + TIMING.settle_s + 0.01)
    assert a.live() == (0, 1, 2)


def test_the_stamp_bound_is_a_session_rule_and_the_simulator_admits_as_it_is():
    """A session with a stamp guard refuses a bid relaying another agent's stamp at the wire's
    maximum (its culprit named), takes an honest one unchanged; a session without a guard (the
    simulator's) admits every bid as it is."""
    from dataclasses import replace

    from aicbba_daemon.core.stamps import MAX_STAMP, StampGuard

    scn = generate("uniform", 3, 6, seed=1)
    t0 = 1_700_000_000_000
    guarded = AgentSession(CbbaEngine(scn.problem, 0, "H1"), timing=TIMING, stamps=StampGuard(3, 0))
    bare = AgentSession(CbbaEngine(scn.problem, 0, "H1"), timing=TIMING)
    honest = replace(AgentSession(CbbaEngine(scn.problem, 1, "H1")).message(), s=np.array([t0, t0, t0], dtype=np.int64))
    for k in (1, 2):
        guarded.admit(replace(honest, sender=k), 1.0, t0)  # each heard directly once
    msg, res = guarded.admit(honest, 1.0, t0)
    assert res is not None and res.culprit is None and msg.s is honest.s
    forged = replace(honest, s=np.array([t0, t0, MAX_STAMP], dtype=np.int64))
    msg, res = guarded.admit(forged, 1.1, t0 + 100)
    assert res is not None and res.culprit == 2
    msg, res = bare.admit(forged, 1.1, t0 + 100)
    assert res is None and msg is forged


def test_an_agent_cut_off_from_most_of_the_swarm_comes_back_as_a_new_incarnation():
    """Agent 0 loses every other token at once (its relay router died): it releases them all and,
    alone, claims more. When they are back its claims of before count for nothing, the lock of
    the task its robot executed included, and it bids afresh one period later. Agent 1, which
    lost only agent 0 (one of five), keeps its claims when agent 0 returns."""
    from aicbba_daemon.session.progress import start_task

    sessions = _swarm(n=5, m=15, seed=3)
    for t in (0.0, 0.1, 0.2, 0.3):
        _exchange(sessions, t)
        for s in sessions:
            s.sent(t)
            for k in range(5):
                s.beat(k, t)
            s.sweep(t)
    a, b = sessions[0], sessions[1]
    assert a.members.peak == 5 and a.state.path, "agent 0 holds tasks before it is cut off"
    locked = a.state.path[0]
    assert start_task(a, locked, 0.3) is None
    for k in range(1, 5):
        a.token(k, False, 0.35)
    b.token(0, False, 0.35)
    swept = a.sweep(0.35)
    assert sorted(k for k, _ in swept.departed) == [1, 2, 3, 4] and a.members.cut_off
    assert not b.sweep(0.35).reincarnated and not b.members.cut_off, "one of five gone is no cut-off"
    a.sent(0.35)
    a.step([], 400, 0.4)
    alone = set(a.state.path)
    assert len(alone) > 1, "alone, it claims more"
    b_claims = b.state.z.copy()
    for k in range(1, 5):
        a.token(k, True, 0.45)
        a.beat(k, 0.45)
    b.token(0, True, 0.45)
    b.beat(0, 0.45)
    swept = a.sweep(0.45)
    assert swept.reincarnated and a.incarnation == 1 and not a.members.cut_off
    assert not (a.state.z == 0).any() and a.state.path == () and not a.locked
    assert math.isclose(a.hold_until, 0.45 + TIMING.period_s) and not a.wants_step(True, 0.5)
    assert not b.sweep(0.45).reincarnated and np.array_equal(b.state.z, b_claims)
    assert not a.sweep(0.5).reincarnated, "one return, one new incarnation"


def test_a_finished_task_stays_finished_when_its_agent_restarts():
    """Agent 0's robot finished a task, then agent 0 restarts with a fresh view and bids on it
    again: the others keep the finish (a done claim only ever rises, the table may not lower it),
    and agent 0 learns from their bids that it finished the task: done, at the head of its path,
    in no bid of its own again."""
    from aicbba_daemon.core.cbba import DONE_BID
    from aicbba_daemon.session.progress import done_task, start_task

    sessions = _swarm(n=3, m=9, seed=5)
    for t in (0.0, 0.1, 0.2, 0.3):
        _exchange(sessions, t)
    a, b = sessions[0], sessions[1]
    j = a.state.path[0]
    assert start_task(a, j, 0.3) is None and done_task(a, j, 0.3) is None
    for t in (0.4, 0.5, 0.6):
        _exchange(sessions, t)
    assert b.state.y[j] >= DONE_BID and b.state.z[j] == 0
    fresh = AgentSession(CbbaEngine(a.problem, 0, "H2"), timing=TIMING, tokens=range(3))
    fresh.step([], 700, 0.7)  # alone, it bids on everything it can, the finished task too
    assert j in fresh.state.path and fresh.state.y[j] < DONE_BID
    msg = fresh.message()
    b.step([msg], 710, 0.71)
    assert b.state.y[j] >= DONE_BID and b.state.z[j] == 0, "the finish is not undone by a fresh bid"
    fresh.step([b.message()], 720, 0.72)
    assert j in fresh.done and fresh.state.path[0] == j and fresh.state.y[j] >= DONE_BID
    assert fresh.state.path.count(j) == 1, "once in the path (a restarted agent listed it twice)"
    assert j not in fresh.state.bundle


def test_a_finish_heard_from_a_departed_agent_is_taken():
    """Agent 1 finished a task and departed before agent 0 read its bid: agent 0 released it
    (the finish unknown to it) and still takes the finish from that last bid, whose other
    claims it ignores as a departed agent's."""
    from aicbba_daemon.core.cbba import DONE_BID
    from aicbba_daemon.session.progress import done_task, start_task

    sessions = _swarm(n=3, m=9, seed=6)
    for t in (0.0, 0.1, 0.2, 0.3):
        _exchange(sessions, t)
        for s in sessions:
            for k in range(3):
                s.beat(k, t)
            s.sweep(t)
    a, b = sessions[0], sessions[1]
    j = b.state.path[0]
    assert start_task(b, j, 0.3) is None and done_task(b, j, 0.3) is None
    last = b.message()  # b's last word, unread by a
    b.step([], 310, 0.31)
    a.token(1, False, 0.32)
    a.sweep(0.32)
    assert 1 in a.departed and a.state.y[j] < DONE_BID
    a.step([last], 330, 0.33)
    assert a.state.y[j] >= DONE_BID and a.state.z[j] == 1, "the finish is a fact"
    assert not any(a.state.z[k] == 1 and a.state.y[k] < DONE_BID for k in range(len(a.state.z)))
