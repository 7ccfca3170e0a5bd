"""Wire schemas: round trips, and every malformed message rejected with WireError (never anything else)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import BidMessage, digest
from aicbba_daemon.transport.wire import (
    MAX_MESSAGE_BYTES,
    MAX_MISSION_AGENTS,
    MAX_MISSION_BYTES,
    MAX_MISSION_TASKS,
    SCHEMA_VERSION,
    Mission,
    MissionMismatch,
    Status,
    WireError,
    bid_size_bound,
    decode_assignment,
    decode_bid,
    decode_mission,
    decode_status,
    encode_assignment,
    encode_bid,
    encode_mission,
    encode_status,
)
from aicbba_daemon.transport.wirebase import deflate

N, M = 3, 4


def bid(**kw) -> BidMessage:
    base = dict(
        sender=1,
        y=np.array([3.0, 0.0, 2.5, 1.0]),
        z=np.array([1, -1, 0, 2], dtype=np.int32),
        s=np.array([10, 20, 30], dtype=np.int64),
        heuristic="H2",
    )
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


@pytest.mark.parametrize(
    "data, field",
    [
        (b"", "payload"),
        (b"\xc1\xc1\xc1", "payload"),
        (msgpack.packb([1, 2, 3]), "payload"),
        (b"\x00" * (MAX_MESSAGE_BYTES + 1), "size"),
        (raw_bid(v=SCHEMA_VERSION + 1), "v"),
        (raw_bid(v=True), "v"),
        (raw_bid(v=1.0), "v"),
        (raw_bid(v="1"), "v"),
        (raw_bid(v=None), "v"),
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
        (raw_bid(s=np.array([1, 2**53 + 1, 3], dtype="<i8").tobytes()), "s"),
        (raw_bid(extra=[[1], [2]]), "payload"),
        (raw_bid(y=None), "y"),
        (raw_bid(y=[1.0, 2.0, 3.0, 4.0]), "y"),
    ],
)
def test_bad_bids_rejected(data, field):
    """Each malformed bid raises WireError whose message starts with the offending field."""
    with pytest.raises(WireError) as exc:
        decode_bid(data, mission="m1", n_agents=N, n_tasks=M)
    assert str(exc.value).startswith(field)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_only_raise_wire_error(data):
    """Arbitrary bytes never crash a decoder with anything but WireError."""
    for decode in (
        lambda d: decode_bid(d, mission="m1", n_agents=N, n_tasks=M),
        lambda d: decode_status(d, mission="m1", n_agents=N, n_tasks=M),
        decode_mission,
        lambda d: decode_assignment(d, mission="m1"),
    ):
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


def mission(**kw) -> Mission:
    base = dict(
        mission_id="m1",
        scenario={"version": 1},
        algorithm="cbba",
        heuristic="auto",
        seed=7,
        fault={"drop": 0.1},
        settle_ms=50.0,
        period_ms=80.0,
        dead_ms=900.0,
    )
    base.update(kw)
    return Mission(**base)


def test_mission_round_trip_and_checks():
    """A mission round-trips; an unknown algorithm or heuristic is refused."""
    m = mission()
    assert decode_mission(encode_mission(m)) == m
    for change in ({"algorithm": "sga"}, {"heuristic": "H7"}, {"period_ms": 0.0}):
        bad = Mission(**{**m.__dict__, **change})
        with pytest.raises(WireError):
            decode_mission(encode_mission(bad))


@pytest.mark.parametrize(
    "change, field",
    [
        ({"period_ms": 0.001}, "period_ms"),
        ({"period_ms": 9.99}, "period_ms"),
        ({"period_ms": 10_001.0}, "period_ms"),
        ({"period_ms": float("nan")}, "period_ms"),
        ({"settle_ms": 5.0}, "settle_ms"),
        ({"settle_ms": 60_001.0}, "settle_ms"),
        ({"dead_ms": 239.0}, "dead_ms"),
        ({"dead_ms": 600_001.0}, "dead_ms"),
        ({"dead_ms": float("inf")}, "dead_ms"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**63}, "seed"),
    ],
)
def test_mission_timing_and_seed_bounds(change, field):
    """Timing outside the documented bounds (period 10..10 000 ms, settle 10..60 000 ms, dead
    3 periods..600 000 ms) and seeds outside 0..2**63-1 are refused, naming the field."""
    with pytest.raises(WireError) as exc:
        decode_mission(msgpack.packb({**msgpack.unpackb(encode_mission(mission()), raw=False), **change}))
    assert str(exc.value).startswith(field)


def test_mission_bounds_are_inclusive():
    """The bounds themselves are accepted (dead_ms exactly 3 periods)."""
    for kw in (
        {"period_ms": 10.0, "settle_ms": 10.0, "dead_ms": 30.0},
        {"period_ms": 10_000.0, "settle_ms": 60_000.0, "dead_ms": 30_000.0},
        {"dead_ms": 600_000.0},
    ):
        assert decode_mission(encode_mission(mission(**kw))) == mission(**kw)


def test_mission_size_limits_of_the_daemons():
    """A mission over 700 tasks or 256 agents is refused (an agent's M x M distances must fit in
    its 80 MB); the limits themselves pass."""
    for key, cap in (("tasks", MAX_MISSION_TASKS), ("agents", MAX_MISSION_AGENTS)):
        ok = mission(scenario={key: [{}] * cap})
        assert decode_mission(encode_mission(ok)) == ok
        with pytest.raises(WireError, match="^scenario"):
            decode_mission(encode_mission(mission(scenario={key: [{}] * (cap + 1)})))


def test_mission_container_bomb_refused():
    """A mission under the size cap but made of 200 000 empty lists is refused while unpacking."""
    bomb = msgpack.packb({**msgpack.unpackb(encode_mission(mission()), raw=False), "scenario": {"x": [[]] * 200_000}})
    assert len(bomb) < MAX_MISSION_BYTES
    with pytest.raises(WireError, match="payload"):
        decode_mission(bomb)


def status(**kw) -> Status:
    """A consistent status of agent 1: path = the tasks z gives to agent 1, digest of (y, z)."""
    y, z = np.array([3.0, 0.0, 2.5, 1.0]), np.array([1, -1, 0, 1], dtype=np.int32)
    d = digest(bid(y=y, z=z))
    base = dict(
        mission_id="m1",
        agent="a1",
        index=1,
        digest=d,
        rounds=5,
        settled=True,
        heuristic="H1",
        path=(3, 0),
        counters={"bids_sent": 3},
        quiet_ms=12,
        live=(0, 1, 2),
        y=y,
        z=z,
    )
    base.update(kw)
    return Status(**base)


def raw_status(compact: bool = False, **changes) -> bytes:
    """A status with ``changes`` to its fields, plain, or compact (the changed plain status deflated)."""
    obj = msgpack.unpackb(encode_status(status(), compact=False), raw=False)
    obj.update(changes)
    plain = msgpack.packb(obj, use_bin_type=True)
    if not compact:
        return plain
    return msgpack.packb({"v": 1, "kind": "status", "mission": "m1", "x": deflate(plain)}, use_bin_type=True)


def test_the_compact_status_is_the_plain_one_deflated_and_checked_alike():
    st_ = status()
    compact, plain = encode_status(st_), encode_status(st_, compact=False)
    assert decode_status(compact, mission="m1", n_agents=N, n_tasks=M) == st_
    assert decode_status(plain, mission="m1", n_agents=N, n_tasks=M) == st_  # both forms are read
    assert msgpack.unpackb(compact, raw=False).keys() == {"v", "kind", "mission", "x"}
    for changes, field in (({"digest": "0" * 16}, "digest"), ({"path": [3]}, "path"), ({"h": "H7"}, "h")):
        with pytest.raises(WireError, match=f"^{field}"):
            decode_status(raw_status(compact=True, **changes), mission="m1", n_agents=N, n_tasks=M)
    with pytest.raises(MissionMismatch):
        decode_status(compact, mission="m2", n_agents=N, n_tasks=M)
    bomb = msgpack.packb({"v": 1, "kind": "status", "mission": "m1", "x": deflate(bytes(10**6))}, use_bin_type=True)
    with pytest.raises(WireError, match="^x: inflates past"):
        decode_status(bomb, mission="m1", n_agents=N, n_tasks=M)
    tail = msgpack.packb({"v": 1, "kind": "status", "mission": "m1", "x": deflate(plain) + b"!"}, use_bin_type=True)
    with pytest.raises(WireError, match="^x: not one complete"):
        decode_status(tail, mission="m1", n_agents=N, n_tasks=M)


def test_status_round_trip_and_checks():
    """A status round-trips with its (y, z); a path with repeated or out-of-range tasks is refused."""
    st_ = status()
    back = decode_status(encode_status(st_), mission="m1", n_agents=N, n_tasks=M)
    assert back == st_ and back.z.dtype == np.int32 and back.y.dtype == np.float64
    for path in ((3, 3), (4,)):
        with pytest.raises(WireError, match="path"):
            decode_status(encode_status(status(path=path)), mission="m1", n_agents=N, n_tasks=M)
    with pytest.raises(MissionMismatch, match="mission") as exc:
        decode_status(encode_status(st_), mission="m2", n_agents=N, n_tasks=M)
    assert exc.value.got == "m1"


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"v": True}, "v"),
        ({"v": 1.0}, "v"),
        ({"quiet_ms": -1}, "quiet_ms"),
        ({"quiet_ms": 10**15}, "quiet_ms"),
        ({"quiet_ms": 86_400_001}, "quiet_ms"),
        ({"quiet_ms": 1.5}, "quiet_ms"),
        ({"rounds": -1}, "rounds"),
        ({"rounds": 10**9 + 1}, "rounds"),
        ({"counters": {"x": -1}}, "counters"),
        ({"counters": {"x": 2**53 + 1}}, "counters"),
        ({"counters": {"x": True}}, "counters"),
        ({"counters": {f"c{i}": 1 for i in range(129)}}, "counters"),
        ({"counters": {"x" * 161: 1}}, "counters"),
        ({"digest": "0" * 16}, "digest"),
        ({"path": [3]}, "path"),  # z gives tasks 0 and 3 to agent 1: a path of task 3 alone contradicts it
        ({"path": [3, 0, 2]}, "path"),  # task 2 is agent 0's in z
        ({"z": np.array([1, -1, 0, 3], dtype="<i4").tobytes()}, "z"),
        ({"y": np.array([1.0, np.nan, 0, 0]).tobytes()}, "y"),
        ({"y": b"\x00" * 8}, "y"),
        ({"live": [0, 0]}, "live"),
        ({"index": 3}, "index"),
        ({"h": "H7"}, "h"),
    ],
)
def test_bad_statuses_rejected(changes, field):
    """Each malformed or inconsistent status raises WireError naming the offending field: strict
    v, bounded quiet_ms, rounds and counters, the digest of (y, z), the path against z."""
    with pytest.raises(WireError) as exc:
        decode_status(raw_status(**changes), mission="m1", n_agents=N, n_tasks=M)
    assert str(exc.value).startswith(field), str(exc.value)


def test_strict_version_in_every_decoder():
    """``v`` equal to True or 1.0 (equal to 1 in Python) is refused by every decoder."""
    valid = {
        "bid": (encode_bid(bid(), "m1"), lambda d: decode_bid(d, mission="m1", n_agents=N, n_tasks=M)),
        "status": (encode_status(status()), lambda d: decode_status(d, mission="m1", n_agents=N, n_tasks=M)),
        "mission": (encode_mission(mission()), decode_mission),
        "assignment": (encode_assignment("m1", {"assignment": {}}), lambda d: decode_assignment(d, mission="m1")),
    }
    for data, decode in valid.values():
        decode(data)
        for v in (True, 1.0, 2, -1, None):
            with pytest.raises(WireError, match="^v"):
                decode(msgpack.packb({**msgpack.unpackb(data, raw=False), "v": v}, use_bin_type=True))


def test_bid_size_bound_holds_for_valid_bids():
    """Every valid bid is within the bound receivers apply before storing a payload."""
    for n, m in ((1, 1), (3, 4), (100, 1000)):
        msg = bid(
            sender=n - 1,
            y=np.full(m, 1e300),
            z=np.full(m, n - 1, dtype=np.int32),
            s=np.full(n, 2**53, dtype=np.int64),
            heuristic="H4",
        )
        mid = "scenario-name-that-is-long-" + "x" * 200
        assert len(encode_bid(msg, mid)) <= bid_size_bound(mid, n, m)


def test_assignment_round_trip():
    """The final assignment carries the result document."""
    res = {"assignment": {"a0": ["t1"]}, "score": 1.0}
    assert decode_assignment(encode_assignment("m1", res), mission="m1") == res
    with pytest.raises(WireError):
        decode_assignment(encode_assignment("m1", {"score": 1.0}), mission="m1")


# ----------------------------------------------------------------------------- fuzzing

_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=True)
    | st.text(max_size=20)
    | st.binary(max_size=64),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)

DECODERS = {
    "bid": (lambda: encode_bid(bid(), "m1"), lambda d: decode_bid(d, mission="m1", n_agents=N, n_tasks=M)),
    "status": (lambda: encode_status(status()), lambda d: decode_status(d, mission="m1", n_agents=N, n_tasks=M)),
    "mission": (lambda: encode_mission(mission(scenario={"agents": [{"id": "a0"}], "version": 1})), decode_mission),
    "assignment": (
        lambda: encode_assignment("m1", {"assignment": {"a0": ["t1"]}, "score": 1.5}),
        lambda d: decode_assignment(d, mission="m1"),
    ),
}


def _only_wire_errors(decode, data: bytes) -> None:
    try:
        decode(data)
    except WireError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(DECODERS)), st.data())
def test_mutated_fields_only_raise_wire_error(kind, data):
    """A valid message with one field replaced by any msgpack value, or removed, or with an extra
    field: the decoder either accepts it or raises WireError, never anything else."""
    make, decode = DECODERS[kind]
    obj = msgpack.unpackb(make(), raw=False)
    key = data.draw(st.sampled_from(sorted(obj) + ["extra"]))
    if data.draw(st.booleans()) and key in obj:
        obj.pop(key)
    else:
        obj[key] = data.draw(_VALUES)
    _only_wire_errors(decode, msgpack.packb(obj, use_bin_type=True))


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(sorted(DECODERS)),
    st.lists(
        st.tuples(st.integers(0, 10**6), st.integers(0, 255), st.sampled_from(["flip", "insert", "delete"])),
        min_size=1,
        max_size=6,
    ),
)
def test_mutated_bytes_only_raise_wire_error(kind, edits):
    """A valid message with bytes flipped, inserted or deleted: accepted or WireError, nothing else."""
    make, decode = DECODERS[kind]
    buf = bytearray(make())
    for pos, val, op in edits:
        pos %= max(1, len(buf))
        if op == "flip" and buf:
            buf[pos] ^= val or 1
        elif op == "insert":
            buf.insert(pos, val)
        elif buf:
            del buf[pos]
    _only_wire_errors(decode, bytes(buf))


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(DECODERS)), st.binary(max_size=400))
def test_random_bytes_in_every_decoder(kind, raw):
    """Random bytes, also behind a valid msgpack map header: only WireError."""
    decode = DECODERS[kind][1]
    for data in (raw, b"\x8f" + raw, b"\xdf\xff\xff\xff\xff" + raw, memoryview(raw)):
        _only_wire_errors(decode, data)


def _outcome(decode, data: bytes):
    try:
        m = decode(data)
    except WireError as exc:
        return type(exc).__name__, str(exc)
    return m.sender, m.heuristic, m.y.tobytes(), m.y.dtype, m.z.tobytes(), m.z.dtype, m.s.tobytes(), m.s.dtype


def _packed(values, dtype: str, n: int):
    """Arrays of length n (sometimes n +- 1) drawn from boundary ``values``, as raw bytes."""
    exact = st.lists(st.sampled_from(values), min_size=n, max_size=n)
    return (exact | exact | exact | st.lists(st.sampled_from(values), min_size=n - 1, max_size=n + 1)).map(
        lambda v: np.array(v, dtype=dtype).tobytes()
    )


_BID_FIELDS = {
    "mission": st.sampled_from(["m1", "m1", "m2", ""]) | _VALUES,
    "sender": st.sampled_from([-1, 0, N - 1, N, True]) | _VALUES,
    "h": st.sampled_from(["H1", "H4", "H9", ""]) | _VALUES,
    "y": _packed([0.0, -0.0, 1.5, -1e-300, np.inf, np.nan, 1e308], "<f8", M) | _VALUES,
    "z": _packed([-2, -1, 0, N - 1, N], "<i4", M) | _VALUES,
    "s": _packed([0, -1, 7, 2**53, 2**53 + 1], "<i8", N) | _VALUES,
}


@settings(max_examples=600, deadline=None)
@given(st.data())
def test_the_fast_bid_path_decides_exactly_as_the_checked_one(data):
    """decode_bid's fast path accepts exactly what the field-by-field decoder accepts, with the same
    arrays and dtypes, and otherwise raises the same error."""
    from aicbba_daemon.transport.wire import _decode_bid_checked
    from aicbba_daemon.transport.wirebase import _unpack

    obj = msgpack.unpackb(encode_bid(bid(), "m1"), raw=False)
    for key in data.draw(st.sets(st.sampled_from(sorted(_BID_FIELDS)), max_size=3)):
        if data.draw(st.integers(0, 9)) == 0:
            obj.pop(key)
        else:
            obj[key] = data.draw(_BID_FIELDS[key])
    raw = msgpack.packb(obj, use_bin_type=True)
    fast = _outcome(lambda d: decode_bid(d, mission="m1", n_agents=N, n_tasks=M), raw)
    checked = _outcome(
        lambda d: _decode_bid_checked(_unpack(d, "bid", MAX_MESSAGE_BYTES), mission="m1", n_agents=N, n_tasks=M), raw
    )
    assert fast == checked
