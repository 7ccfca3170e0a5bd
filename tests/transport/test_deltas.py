"""The compact bid forms (transport/deltas.py): a delta on the sender's last full state, or the
whole state as a delta on the null base. Round trips are exact, the sender's choice follows its
rules, and decoding is as strict as the full bid's: anything wrong raises WireError."""

from __future__ import annotations

import math
import zlib

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import BidMessage, digest
from aicbba_daemon.transport.beats import Beat, decode_beat, encode_beat
from aicbba_daemon.transport.deltas import (
    NULL_ID,
    SMALL,
    Bases,
    Delta,
    Outbox,
    _within,
    base_id,
    decode_any,
    encode_delta,
    is_delta,
    null_base,
)
from aicbba_daemon.transport.deltas import base_of as _base_of
from aicbba_daemon.transport.wire import MAX_STAMP, WireError, bid_size_bound, decode_bid, encode_bid


def same(a: BidMessage, b: BidMessage) -> bool:
    """Equal bit for bit (so equal digests), sender and heuristic included."""
    return (
        a.sender == b.sender
        and a.heuristic == b.heuristic
        and np.asarray(a.y, dtype="<f8").tobytes() == np.asarray(b.y, dtype="<f8").tobytes()
        and np.array_equal(a.z, b.z)
        and a.z.dtype == b.z.dtype == np.int32
        and np.array_equal(a.s, b.s)
        and a.s.dtype == b.s.dtype == np.int64
    )


@st.composite
def states(draw, n: int | None = None, m: int | None = None):
    n = n or draw(st.integers(1, 12))
    m = m or draw(st.integers(1, 40))
    sender = draw(st.integers(0, n - 1))
    y = np.array(draw(st.lists(st.sampled_from([0.0, -0.0, 1.5, 41.1, 1e300, 7.25]), min_size=m, max_size=m)))
    z = np.array(draw(st.lists(st.integers(-1, n - 1), min_size=m, max_size=m)), dtype=np.int32)
    s = np.array(draw(st.lists(st.integers(0, MAX_STAMP), min_size=n, max_size=n)), dtype=np.int64)
    h = draw(st.sampled_from(["H1", "H2", "H3", "H4"]))
    return BidMessage(sender, y, z, s, h)


@st.composite
def pairs(draw):
    """A base state and a later one of the same sender: some entries changed, some not."""
    old = draw(states())
    n, m = len(old.s), len(old.y)
    new = draw(states(n, m))
    keep_t = np.array(draw(st.lists(st.booleans(), min_size=m, max_size=m)))
    keep_a = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    y, z, s = (
        np.where(keep_t, old.y, new.y),
        np.where(keep_t, old.z, new.z).astype(np.int32),
        np.where(keep_a, old.s, new.s),
    )
    return old, BidMessage(old.sender, y, z, s.astype(np.int64), new.heuristic)


@settings(max_examples=300, deadline=None)
@given(pairs())
def test_a_delta_applied_to_its_base_is_the_message_bit_for_bit(pair):
    """Random states: decoding a delta and applying it to its base gives exactly the message the
    sender would have sent in full (same digest); the compact full needs no base at all."""
    old, new = pair
    n, m = len(old.s), len(old.y)
    rx = Bases(n, m)
    rx.hold(old)
    got = decode_any(encode_delta(new, _base_of(old), "m1"), mission="m1", n_agents=n, n_tasks=m)
    assert isinstance(got, Delta) and got.base == base_id(old.y, old.z, old.s)
    out = rx.apply(got)
    assert out is not None and same(out, new) and digest(out) == digest(new)
    full = decode_any(encode_delta(new, null_base(n, m), "m1"), mission="m1", n_agents=n, n_tasks=m)
    assert isinstance(full, Delta) and full.base == NULL_ID
    out = Bases(n, m).apply(full)
    assert out is not None and same(out, new)


@settings(max_examples=100, deadline=None)
@given(pairs())
def test_a_delta_on_another_base_is_not_applied(pair):
    """A receiver holding another base of the sender (or none) applies nothing: unbased."""
    old, new = pair
    n, m = len(old.s), len(old.y)
    other = BidMessage(old.sender, old.y, old.z, old.s + 1 if old.s[0] < MAX_STAMP else old.s - 1, old.heuristic)
    got = decode_any(encode_delta(new, _base_of(old), "m1"), mission="m1", n_agents=n, n_tasks=m)
    assert Bases(n, m).apply(got) is None
    rx = Bases(n, m)
    rx.hold(other)
    assert rx.apply(got) is None


def test_the_sender_chooses_the_form_by_its_rules():
    """The first bid is a full state; a small change a delta; a receiver's request, the slow
    timer and a delta not much smaller than the full state each give a full state (its new base)."""
    n, m = 4, 60
    rng = np.random.default_rng(1)
    y = np.round(rng.uniform(10, 50, m), 1)
    z = rng.integers(-1, n, m).astype(np.int32)
    s = np.arange(1, n + 1, dtype=np.int64) * 1_000_000
    box = Outbox(refresh_s=5.0, fraction=0.6)
    msg = BidMessage(0, y, z, s, "H2")
    first, full = box.encode(msg, "m1", 0.0)
    assert full and not is_delta(first)
    small = BidMessage(0, np.r_[y[:-1], 99.5], z, s + 5, "H2")
    data, full = box.encode(small, "m1", 0.1)
    assert not full and is_delta(data) and len(data) < 100
    rx = Bases(n, m)
    assert same(rx.read(first, mission="m1"), msg) and same(rx.read(data, mission="m1"), small)
    box.request()
    assert box.encode(small, "m1", 0.3)[1] and not box.wanted
    assert not box.encode(small, "m1", 5.2)[1]  # 4.9 s after the last full
    assert box.encode(small, "m1", 5.4)[1]  # the slow timer
    moved = BidMessage(0, y[::-1].copy(), z[::-1].copy(), s + 9, "H2")
    assert box.encode(moved, "m1", 5.5)[1]  # most entries changed: a full state
    assert box.fulls == 4 and box.deltas == 2


def test_the_inbox_tells_the_forms_apart_by_their_first_bytes():
    """is_delta: a delta on a real base; not a plain full bid nor a compact full (a base)."""
    msg = BidMessage(1, np.array([1.0, 0.0]), np.array([1, -1], dtype=np.int32), np.array([3, 4]), "H1")
    assert not is_delta(encode_bid(msg, "m1"))
    assert not is_delta(encode_delta(msg, null_base(2, 2), "m1"))
    assert is_delta(encode_delta(msg, _base_of(msg), "m1"))
    assert not is_delta(b"") and not is_delta(b"\x80")


def test_the_size_bound_holds_for_both_forms():
    """Every valid bid of either form, incompressible values included, is within bid_size_bound."""
    rng = np.random.default_rng(0)
    for n, m in ((1, 1), (3, 4), (30, 150), (256, 700)):
        mid = "scenario-name-that-is-long-" + "x" * 200
        msg = BidMessage(
            n - 1,
            rng.uniform(0, 1e300, m),
            np.full(m, n - 1, dtype=np.int32),
            rng.integers(0, MAX_STAMP, n, dtype=np.int64),
            "H4",
        )
        bound = bid_size_bound(mid, n, m)
        assert len(encode_bid(msg, mid)) <= bound
        assert len(encode_delta(msg, null_base(n, m), mid)) <= bound
        assert len(encode_delta(msg, _base_of(BidMessage(0, msg.y + 1, msg.z, msg.s + 1, "H1")), mid)) <= bound


def test_a_plain_full_bid_still_decodes_and_becomes_the_base():
    """decode_any reads the plain full form as decode_bid does; decode_bid refuses a delta."""
    msg = BidMessage(1, np.array([2.0, 0.0, 3.0]), np.array([1, -1, 0], dtype=np.int32), np.array([5, 6]), "H2")
    rx = Bases(2, 3)
    assert same(rx.read(encode_bid(msg, "m1"), mission="m1"), msg)
    later = BidMessage(1, np.array([2.0, 4.0, 3.0]), np.array([1, 1, 0], dtype=np.int32), np.array([5, 9]), "H2")
    assert same(rx.read(encode_delta(later, _base_of(msg), "m1"), mission="m1"), later)
    with pytest.raises(WireError, match="^y"):
        decode_bid(encode_delta(later, _base_of(msg), "m1"), mission="m1", n_agents=2, n_tasks=3)


N, M = 3, 12
GOOD = BidMessage(1, np.linspace(0, 5, M), np.array([1, -1, 0, 2] * 3, dtype=np.int32), np.array([7, 8, 9]), "H3")


def packed(body: bytes, **changes) -> bytes:
    """A delta map of GOOD on the null base with the body ``body`` (deflated) and fields changed."""
    obj = msgpack.unpackb(encode_delta(GOOD, null_base(N, M), "m1"), raw=False)
    c = zlib.compressobj(1, zlib.DEFLATED, -15)
    obj["x"] = c.compress(body) + c.flush()
    obj.update(changes)
    return msgpack.packb(obj, use_bin_type=True)


def body(tasks: list[int], agents: list[int], y=None, z=None, s=None, pad_t: int = 0, pad_a: int = 0) -> bytes:
    tm, am = np.zeros(16, dtype=bool), np.zeros(8, dtype=bool)
    tm[tasks], am[agents] = True, True
    tb = bytearray(np.packbits(tm, bitorder="little").tobytes())
    ab = bytearray(np.packbits(am, bitorder="little").tobytes())
    tb[-1] |= pad_t
    ab[-1] |= pad_a
    y = np.full(len(tasks), 1.0) if y is None else np.asarray(y, dtype="<f8")
    z = np.zeros(len(tasks), dtype="<i2") if z is None else np.asarray(z, dtype="<i2")
    s = np.ones(len(agents), dtype="<i8") if s is None else np.asarray(s, dtype="<i8")
    return bytes(tb) + bytes(ab) + y.tobytes() + z.tobytes() + s.tobytes()


@pytest.mark.parametrize(
    "payload, field",
    [
        (packed(body([0, 3], [1], pad_t=0x10)), "x"),  # a bit past the 12 tasks
        (packed(body([0], [1], pad_a=0x08)), "x"),  # a bit past the 3 agents
        (packed(body([0, 1], [2])[:-1]), "x"),  # one byte short
        (packed(body([0, 1], [2]) + b"\x00"), "x"),  # one byte too many
        (packed(b"\x00"), "x"),  # shorter than the masks
        (packed(body([0], [0], y=[np.nan])), "x"),
        (packed(body([0], [0], y=[-1.0])), "x"),
        (packed(body([0], [0], y=[np.inf])), "x"),
        (packed(body([0], [0], z=[3])), "x"),
        (packed(body([0], [0], z=[-2])), "x"),
        (packed(body([0], [0], s=[MAX_STAMP + 1])), "x"),
        (packed(body([0], [0], s=[-1])), "x"),
        (packed(body([0], [0]), x=zlib.compress(b"\x00" * 10_000)), "x"),  # a zlib (not raw) stream
        (packed(body([0], [0]), x=b"\xff\xfe"), "x"),
        (packed(body([0], [0]), b=b"\x00" * 7), "b"),
        (packed(body([0], [0]), b="12345678"), "b"),
        (packed(body([0], [0]), sender=3), "sender"),
        (packed(body([0], [0]), h="H9"), "h"),
        (packed(body([0], [0]), mission=7), "mission"),
    ],
)
def test_bad_deltas_are_refused_naming_the_field(payload, field):
    with pytest.raises(WireError) as exc:
        decode_any(payload, mission="m1", n_agents=N, n_tasks=M)
    assert str(exc.value).startswith(field), str(exc.value)


def test_a_deflate_bomb_and_trailing_bytes_are_refused():
    """Inflating stops at the largest valid body: a stream of 1 MB of zeros is refused after
    reading at most that much; a complete stream followed by more bytes, or a truncated one too."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    bomb = c.compress(b"\x00" * 1_000_000) + c.flush()
    with pytest.raises(WireError, match="^x: inflates past"):
        decode_any(packed(b"", x=bomb), mission="m1", n_agents=N, n_tasks=M)
    c = zlib.compressobj(1, zlib.DEFLATED, -15)
    good = c.compress(body([0], [0])) + c.flush()
    for x in (good + b"\x00", good[:-2]):
        with pytest.raises(WireError, match="^x"):
            decode_any(packed(b"", x=x), mission="m1", n_agents=N, n_tasks=M)
    decode_any(packed(b"", x=good), mission="m1", n_agents=N, n_tasks=M)


_VALUES = st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.binary(max_size=40)


@settings(max_examples=400, deadline=None)
@given(how=st.sampled_from(["field", "bytes", "body"]), data=st.data())
def test_fuzzed_deltas_raise_nothing_but_wire_errors(how, data):
    """Mutated fields, flipped payload bytes, random bodies: a WireError, or a delta that is
    valid in every checked respect (its values in range, as many as the masks say)."""
    valid = encode_delta(GOOD, _base_of(BidMessage(1, GOOD.y + 1, GOOD.z, GOOD.s, "H1")), "m1")
    if how == "field":
        obj = msgpack.unpackb(valid, raw=False)
        obj[data.draw(st.sampled_from(sorted(obj)))] = data.draw(_VALUES)
        payload = msgpack.packb(obj, use_bin_type=True)
    elif how == "bytes":
        buf = bytearray(valid)
        for pos in data.draw(st.lists(st.integers(0, len(buf) - 1), min_size=1, max_size=4)):
            buf[pos] ^= data.draw(st.integers(1, 255))
        payload = bytes(buf)
    else:
        payload = packed(data.draw(st.binary(max_size=200)))
    try:
        got = decode_any(payload, mission="m1", n_agents=N, n_tasks=M)
    except WireError:
        return
    if isinstance(got, Delta):
        assert got.tasks.shape == (M,) and got.agents.shape == (N,)
        assert len(got.y) == len(got.z) == got.tasks.sum() and len(got.s) == got.agents.sum()
        assert np.all(got.y >= 0) and np.all(np.isfinite(got.y)) and np.all((got.z >= -1) & (got.z < N))
        assert np.all((got.s >= 0) & (got.s <= MAX_STAMP)) and 0 <= got.sender < N


def test_a_beat_asks_for_full_states_by_a_bitmap():
    """A beat's want travels as a bitmap (absent when empty); bits past N are refused."""
    b = Beat(mission_id="m1", sender=0, digest="0" * 16, rev=1, stamp=5, want=(1, 9))
    assert decode_beat(encode_beat(b), mission="m1", n_agents=10) == b
    plain = Beat(mission_id="m1", sender=0, digest="0" * 16, rev=1, stamp=5)
    assert b"w" not in msgpack.unpackb(encode_beat(plain), raw=False)
    with pytest.raises(WireError, match="^w"):
        decode_beat(encode_beat(b), mission="m1", n_agents=9)
    obj = {**msgpack.unpackb(encode_beat(plain), raw=False), "w": b"\x01\x00\x00"}
    with pytest.raises(WireError, match="^w"):
        decode_beat(msgpack.packb(obj, use_bin_type=True), mission="m1", n_agents=10)


@pytest.mark.parametrize("n", [1, 5, SMALL, SMALL + 1, 500])
def test_the_range_check_refuses_nan_and_out_of_range_entries_at_every_length(n):
    """``_within`` compares in Python up to ``SMALL`` entries and with numpy past it: the same
    verdicts either way, NaN at any place refused."""
    ok = np.linspace(0.0, 9.0, n)
    assert _within(ok, 0.0, math.inf) and _within(ok.astype(np.int64), 0, 10)
    assert _within(ok[:0], 0.0, 1.0)  # nothing changed
    for at in {0, n // 2, n - 1}:
        for bad in (np.nan, -1e-9, np.inf):
            a = ok.copy()
            a[at] = bad
            assert not _within(a, 0.0, math.inf), (at, bad)
    assert not _within(ok.astype(np.int64), 0, 9) or n == 1  # 9 is past [0, 9) (n=1 holds only 0)
