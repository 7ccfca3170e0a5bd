"""The stamp bound (core/stamps.py) and the engine's stamp arithmetic at the wire's edge."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import CbbaEngine
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.stamps import ADOPT_MARGIN_MS, MAX_STAMP, StampGuard, saturate
from aicbba_daemon.transport.wire import MAX_STAMP as WIRE_MAX_STAMP
from aicbba_daemon.transport.wire import decode_bid, encode_bid

T0 = 1_700_000_000_000  # a wall clock in ms


def guard_with_all_heard(n: int = 4, me: int = 0) -> StampGuard:
    g = StampGuard(n, me)
    for k in range(n):
        g.hear(k, T0, 10.0)
    return g


def test_the_wire_and_the_core_share_the_maximum():
    assert WIRE_MAX_STAMP == MAX_STAMP == 2**53


def test_a_relayed_stamp_past_the_refuse_bound_names_the_victim():
    g = guard_with_all_heard()
    s = np.full(4, T0, dtype=np.int64)
    s[2] = MAX_STAMP
    res = g.check(1, s, 10.5, T0, T0 + 500)
    assert res.culprit == 2 and res.claimed == MAX_STAMP and res.bound == T0 + 500 + 2 * ADOPT_MARGIN_MS


def test_the_bound_grows_with_the_time_since_the_stamp_was_first_heard():
    g = guard_with_all_heard()
    s = np.full(4, T0, dtype=np.int64)
    s[2] = T0 + 60_000 + ADOPT_MARGIN_MS - 1  # said 60 s later by agent 2, a margin ahead
    assert g.check(1, s, 10.0, T0, T0).culprit == 2
    res = g.check(1, s, 70.0, T0, T0 + 60_000)
    assert res.culprit is None and res.s is s and res.clamped == 0


def test_between_the_bounds_the_bid_is_taken_with_the_stamp_clamped():
    g = guard_with_all_heard()
    s = np.full(4, T0, dtype=np.int64)
    s[3] = T0 + ADOPT_MARGIN_MS + 10
    res = g.check(1, s, 10.0, T0, T0)
    assert (
        res.culprit is None
        and res.clamped == 1
        and res.s[3] == T0 + ADOPT_MARGIN_MS
        and s[3] == T0 + ADOPT_MARGIN_MS + 10
    )


def test_what_one_receiver_adopted_another_never_refuses():
    """Receiver A heard agent 2 some latency before receiver B: what A adopts at its adopt bound
    and relays is within B's refuse bound."""
    a, b = StampGuard(4, 0), StampGuard(4, 3)
    a.hear(2, T0, 10.0)
    b.hear(2, T0, 10.4)  # 400 ms later
    forged = np.full(4, T0, dtype=np.int64)
    forged[2] = MAX_STAMP - 1
    a.hear(1, T0, 10.5)
    adopted = a.check(1, np.where(np.arange(4) == 2, T0 + 2 * ADOPT_MARGIN_MS, T0), 10.5, T0, T0)
    assert adopted.culprit is None and adopted.clamped == 1
    relay = adopted.s.copy()
    b.hear(0, T0, 10.6)
    assert b.check(0, relay, 10.6, T0, T0).culprit is None
    assert a.check(1, forged, 10.5, T0, T0).culprit == 2


def test_an_agent_never_heard_directly_is_clamped_never_refused():
    g = StampGuard(3, 0, offset_ms=5000)
    g.hear(1, T0, 1.0)
    s = np.array([T0, T0, MAX_STAMP], dtype=np.int64)
    res = g.check(1, s, 1.0, T0, T0)
    assert res.culprit is None and res.s[2] == T0 + 5000


def test_claims_about_the_receivers_own_clock():
    g = guard_with_all_heard()
    s = np.full(4, T0, dtype=np.int64)
    s[0] = T0 + 1  # a tombstone: one past our own stamp
    res = g.check(1, s, 10.0, T0, T0)
    assert res.culprit is None and res.s is s
    s[0] = T0 + 2 * ADOPT_MARGIN_MS + 1
    assert g.check(1, s, 10.0, T0, T0).culprit == 0


def test_the_senders_own_stamp_is_its_own_word():
    g = guard_with_all_heard()
    s = np.full(4, T0, dtype=np.int64)
    s[1] = MAX_STAMP
    g.hear(1, MAX_STAMP, 10.0)
    assert g.check(1, s, 10.0, T0, T0).culprit is None


def test_bounds_saturate_at_the_maximum():
    g = StampGuard(2, 0)
    g.hear(1, MAX_STAMP - 5, 0.0)
    adopt, refuse = g.bounds(1e9, MAX_STAMP, MAX_STAMP)
    assert adopt.max() == MAX_STAMP and refuse.max() == MAX_STAMP
    assert saturate(MAX_STAMP + 10) == MAX_STAMP and saturate(-3) == 0


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="me"):
        StampGuard(2, 2)
    with pytest.raises(ValueError, match="margin_ms"):
        StampGuard(2, 0, margin_ms=0)


def test_the_engine_never_stamps_past_the_wire_at_the_edge():
    """An agent whose clock entry sits at 2**53 (adopted, or its own clock) keeps stamping 2**53,
    and a release of an agent at 2**53 keeps it there: every bid still decodes."""
    scn = generate("uniform", 2, 3, seed=1)
    eng = CbbaEngine(scn.problem, 0, "H2")
    st0 = eng.initial_state()
    st0.s[:] = MAX_STAMP
    st1, msg = eng.step(st0, [], MAX_STAMP + 5)
    assert st1.s[0] == MAX_STAMP
    decode_bid(encode_bid(msg, "m"), mission="m", n_agents=2, n_tasks=3)
    released = eng.release_agent(st1, 1)
    assert released.s[1] == MAX_STAMP


@given(st.integers(0, MAX_STAMP), st.integers(0, MAX_STAMP), st.floats(0, 1e6))
def test_any_stamps_give_bounds_in_range(heard, own, dt):
    g = StampGuard(3, 0)
    g.hear(1, heard, 0.0)
    adopt, refuse = g.bounds(dt, own, own)
    assert (0 <= adopt).all() and (adopt <= refuse).all() and (refuse <= MAX_STAMP).all()


def _by_bounds(g: StampGuard, sender: int, s: np.ndarray, now: float, own: int, clock: int) -> tuple:
    """What :meth:`StampGuard.check` decides, computed from the bounds alone (no fast path)."""
    adopt, refuse = g.bounds(now, own, clock)
    adopt[sender] = refuse[sender] = MAX_STAMP
    over = s > refuse
    if over.any():
        return ("refused", int(np.argmax(np.where(over, s - refuse, -1))))
    return ("adopted", tuple(np.minimum(s, adopt)), int((s > adopt).sum()))


stamp = st.integers(0, MAX_STAMP) | st.integers(T0 - 5000, T0 + 10_000)


@given(
    heard=st.lists(st.none() | stamp, min_size=4, max_size=4),
    s=st.lists(stamp, min_size=4, max_size=4),
    sender=st.integers(1, 3),
    own=stamp,
    dt=st.floats(0, 100),
)
def test_the_fast_path_decides_as_the_bounds_do(heard, s, sender, own, dt):
    """``check`` skips the bounds when every relayed stamp is at most what the receiver heard
    from that agent itself (and its own entry at most its own stamp): on any heard stamps, any
    claims and any times, it refuses, clamps and adopts exactly as the bounds say."""
    g = StampGuard(4, 0)
    for k, h in enumerate(heard):
        if h is not None and k:
            g.hear(k, h, 1.0)
    arr = np.array(s, dtype=np.int64)
    res = g.check(sender, arr, 1.0 + dt, own, own)
    want = _by_bounds(g, sender, arr, 1.0 + dt, own, own)
    got = ("refused", res.culprit) if res.culprit is not None else ("adopted", tuple(res.s), res.clamped)
    assert got == want
