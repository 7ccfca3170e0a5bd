"""Wire schemas: round trips, and every malformed message rejected with WireError (never anything else)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.transport.wire import (MAX_MESSAGE_BYTES, SCHEMA_VERSION, Mission, Status, WireError,
                                          decode_assignment, decode_bid, decode_mission, decode_status,
                                          encode_assignment, encode_bid, encode_mission, encode_status)

N, M = 3, 4


def bid(**kw) -> BidMessage:
    base = dict(sender=1, y=np.array([3.0, 0.0, 2.5, 1.0]), z=np.array([1, -1, 0, 2], dtype=np.int32),
                s=np.array([10, 20, 30], dtype=np.int64), heuristic="H2")
    base.update(kw)
    return BidMessage(**base)


def raw_bid(**changes) -> bytes:
    """A valid bid map with some fields changed (None removes the field), packed."""
    obj = msgpack.unpackb(encode_bid(bid(), "m1"), raw=False)
    for k, v in changes.items():
        if v is None:
            obj.pop(k)
        else:
            obj[k] = v
    return msgpack.packb(obj, use_bin_type=True)


def test_bid_round_trip():
    """A bid decodes to the same arrays, dtypes and fields it was encoded from."""
    msg = decode_bid(encode_bid(bid(), "m1"), mission="m1", n_agents=N, n_tasks=M)
    assert msg.sender == 1 and msg.heuristic == "H2"
    np.testing.assert_array_equal(msg.y, bid().y)
    np.testing.assert_array_equal(msg.z, bid().z)
    np.testing.assert_array_equal(msg.s, bid().s)
    assert msg.z.dtype == np.int32 and msg.s.dtype == np.int64 and msg.y.dtype == np.float64


@pytest.mark.parametrize("data, field", [
    (b"", "payload"),
    (b"\xc1\xc1\xc1", "payload"),
    (msgpack.packb([1, 2, 3]), "payload"),
    (b"\x00" * (MAX_MESSAGE_BYTES + 1), "size"),
    (raw_bid(v=SCHEMA_VERSION + 1), "v"),
    (raw_bid(kind="status"), "kind"),
    (raw_bid(mission="other"), "mission"),
    (raw_bid(sender=3), "sender"),
    (raw_bid(sender=-1), "sender"),
    (raw_bid(sender=True), "sender"),
    (raw_bid(sender="1"), "sender"),
    (raw_bid(h="H9"), "h"),
    (raw_bid(y=np.array([1.0, 2.0]).tobytes()), "y"),
    (raw_bid(y=np.array([1.0, np.nan, 0, 0]).tobytes()), "y"),
    (raw_bid(y=np.array([1.0, -1.0, 0, 0]).tobytes()), "y"),
    (raw_bid(y=np.array([1.0, np.inf, 0, 0]).tobytes()), "y"),
    (raw_bid(z=np.array([0, 1, 2, 3], dtype="<i4").tobytes()), "z"),
    (raw_bid(z=np.array([0, 1, 2, -2], dtype="<i4").tobytes()), "z"),
    (raw_bid(s=np.array([1, 2], dtype="<i8").tobytes()), "s"),
    (raw_bid(s=np.array([1, -2, 3], dtype="<i8").tobytes()), "s"),
    (raw_bid(y=None), "y"),
    (raw_bid(y=[1.0, 2.0, 3.0, 4.0]), "y"),
])
def test_bad_bids_rejected(data, field):
    """Each malformed bid raises WireError whose message starts with the offending field."""
    with pytest.raises(WireError) as exc:
        decode_bid(data, mission="m1", n_agents=N, n_tasks=M)
    assert str(exc.value).startswith(field)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_only_raise_wire_error(data):
    """Arbitrary bytes never crash a decoder with anything but WireError."""
    for decode in (lambda d: decode_bid(d, mission="m1", n_agents=N, n_tasks=M),
                   lambda d: decode_status(d, mission="m1", n_agents=N, n_tasks=M),
                   decode_mission, lambda d: decode_assignment(d, mission="m1")):
        with pytest.raises(WireError):
            decode(data)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1e6), st.integers(-1, N - 1)), min_size=1, max_size=30))
def test_bid_round_trip_property(entries):
    """Any valid bid vector survives encode/decode exactly."""
    y = np.array([e[0] for e in entries])
    z = np.array([e[1] for e in entries], dtype=np.int32)
    msg = bid(y=y, z=z)
    back = decode_bid(encode_bid(msg, "m"), mission="m", n_agents=N, n_tasks=len(entries))
    np.testing.assert_array_equal(back.y, y)
    np.testing.assert_array_equal(back.z, z)


def test_encoding_over_the_cap_refused():
    """An encoder refuses to produce a message over the size cap."""
    big = MAX_MESSAGE_BYTES // 8
    with pytest.raises(WireError, match="size"):
        encode_bid(bid(y=np.zeros(big), z=np.zeros(big, dtype=np.int32)), "m")


def test_cap_fits_100_agents_1000_tasks():
    """The cap holds a bid of 100 agents x 1000 tasks."""
    msg = bid(sender=0, y=np.ones(1000), z=np.zeros(1000, dtype=np.int32), s=np.ones(100, dtype=np.int64))
    assert len(encode_bid(msg, "m")) < MAX_MESSAGE_BYTES


def test_mission_round_trip_and_checks():
    """A mission round-trips; an unknown algorithm or heuristic is refused."""
    m = Mission("m1", {"version": 1}, "cbba", "auto", 7, {"drop": 0.1}, 50.0, 80.0, 900.0)
    assert decode_mission(encode_mission(m)) == m
    for change in ({"algorithm": "sga"}, {"heuristic": "H7"}, {"period_ms": 0.0}):
        bad = Mission(**{**m.__dict__, **change})
        with pytest.raises(WireError):
            decode_mission(encode_mission(bad))


def test_status_round_trip_and_checks():
    """A status round-trips; a path with repeated or out-of-range tasks is refused."""
    st_ = Status("m1", "a1", 1, "abcd", 5, True, "H1", (2, 0), {"bids_sent": 3}, 12, (0, 1, 2))
    assert decode_status(encode_status(st_), mission="m1", n_agents=N, n_tasks=M) == st_
    for path in ((1, 1), (4,)):
        with pytest.raises(WireError, match="path"):
            decode_status(encode_status(Status(**{**st_.__dict__, "path": path})), mission="m1", n_agents=N, n_tasks=M)
    with pytest.raises(WireError, match="mission"):
        decode_status(encode_status(st_), mission="m2", n_agents=N, n_tasks=M)


def test_assignment_round_trip():
    """The final assignment carries the result document."""
    res = {"assignment": {"a0": ["t1"]}, "score": 1.0}
    assert decode_assignment(encode_assignment("m1", res), mission="m1") == res
    with pytest.raises(WireError):
        decode_assignment(encode_assignment("m1", {"score": 1.0}), mission="m1")
