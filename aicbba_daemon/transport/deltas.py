"""The compact forms of a bid (docs/protocol.md, "bid"): the entries that changed since the
sender's last full state, its *base*, or the whole state as the changes from the empty one.

A base is named by its content: the first 8 bytes of the BLAKE2b hash of its ``y``, ``z`` and
``s`` as a full bid carries them (:func:`base_id`), so a receiver that holds another base of that
sender (an older one, a lost one, one of an earlier life of a restarted sender) can never apply a
delta to it: the delta is refused as *unbased* and the receiver asks for a full state in its
beats (``w``). The *null* base (id: 8 zero bytes; y = 0, z = -1, s = 0) is held by everyone: a
delta on it is a full state (a *compact full*), and becomes its sender's new base like a full bid.

A delta names the changed tasks and agents by bit masks (one bit per task, one per agent, the
padding bits zero) and carries their new values, masks and values in one raw DEFLATE stream
(bids are rewards of few digits: they compress about threefold); applied to its base it gives
exactly the (y, z, s) the sender would have sent in full, so the decision table sees the same.

The sender (:class:`Outbox`) sends a compact full when it has no base yet, when a receiver asked,
on a slow timer (:data:`FULL_REFRESH_S`) and whenever the delta would not be much smaller than
the compact full (more than :data:`DELTA_FRACTION` of it); each full is the new base. A receiver
(:class:`Bases`) holds one base per sender: the last full state of it that it delivered.
"""

from __future__ import annotations

import hashlib
import math
import zlib
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from ..core.cbba import BidMessage
from .wire import full_bid
from .wirebase import (
    HEURISTIC_NAMES,
    MAX_MESSAGE_BYTES,
    MAX_STAMP,
    SCHEMA_VERSION,
    WireError,
    _check_mission,
    _get,
    _get_str,
    _index,
    _pack,
    _unpack,
    inflate,
)

#: A delta is sent only when it is at most this fraction of the compact full's size.
DELTA_FRACTION = 0.6
#: A full state at least this often (seconds) while the agent sends bids at all.
FULL_REFRESH_S = 5.0
BASE_ID_LEN = 8
NULL_ID = bytes(BASE_ID_LEN)
#: Every compact bid starts with this (after its map header), then its base id: a receiver's
#: inbox tells a delta from a full state without decoding (:func:`is_delta`).
_PREFIX = b"".join(msgpack.packb(x) for x in ("v", SCHEMA_VERSION, "kind", "bid", "b"))
_NULL_B = msgpack.packb(NULL_ID, use_bin_type=True)

__all__ = [
    "NULL_ID",
    "Base",
    "Bases",
    "Delta",
    "Outbox",
    "base_id",
    "decode_any",
    "encode_delta",
    "encode_next",
    "is_delta",
    "null_base",
]


@dataclass(frozen=True, eq=False)
class Base:
    """A sender's full state as a delta's base: its arrays and their :func:`base_id`."""

    id: bytes
    y: np.ndarray
    z: np.ndarray
    s: np.ndarray


@dataclass(frozen=True, eq=False, kw_only=True)
class Delta:
    """A decoded, checked delta, not applied yet: the changed tasks (a boolean mask of M) with
    their new ``y`` and ``z`` in task order, the changed agents (a mask of N) with their new
    ``s``; ``base`` its base's id (:data:`NULL_ID`: a full state)."""

    sender: int
    heuristic: str
    base: bytes
    tasks: np.ndarray
    y: np.ndarray
    z: np.ndarray
    agents: np.ndarray
    s: np.ndarray


def _wire(y: np.ndarray, z: np.ndarray, s: np.ndarray) -> tuple[bytes, bytes, bytes]:
    return (
        np.asarray(y, dtype="<f8").tobytes(),
        np.asarray(z, dtype="<i4").tobytes(),
        np.asarray(s, dtype="<i8").tobytes(),
    )


def base_id(y: np.ndarray, z: np.ndarray, s: np.ndarray) -> bytes:
    """The name of a full bid's (y, z, s) as a base: 8 bytes of BLAKE2b over their wire bytes."""
    h = hashlib.blake2b(digest_size=BASE_ID_LEN)
    for part in _wire(y, z, s):
        h.update(part)
    return h.digest()


def base_of(msg: BidMessage) -> Base:
    """A full bid as a base (its arrays are shared: messages are never mutated)."""
    return Base(base_id(msg.y, msg.z, msg.s), msg.y, msg.z, msg.s)


def null_base(n_agents: int, n_tasks: int) -> Base:
    """The base everyone holds: no winners, no bids, no stamps."""
    return Base(NULL_ID, np.zeros(n_tasks), np.full(n_tasks, -1, dtype=np.int32), np.zeros(n_agents, dtype=np.int64))


def is_delta(payload: bytes) -> bool:
    """Whether a payload is laid out as a delta on a real base (by its first bytes, not decoded:
    only :func:`decode_any` checks it); a full bid or a compact full is not."""
    head = bytes(payload[1 : 1 + len(_PREFIX) + len(_NULL_B)])
    return head.startswith(_PREFIX) and head[len(_PREFIX) :] != _NULL_B


def _mask(bits: np.ndarray) -> bytes:
    return np.packbits(bits, bitorder="little").tobytes()


def _changes(msg: BidMessage, base: Base) -> bytes:
    """The uncompressed body of ``msg``'s delta on ``base``: task mask, agent mask, then the
    changed tasks' bids (float64) and winners (int16) and the changed agents' stamps (int64).
    Bids are compared bit for bit, so a -0.0 that replaced a 0.0 travels too."""
    y = np.ascontiguousarray(msg.y, dtype=np.float64)
    z = np.asarray(msg.z, dtype=np.int32)
    s = np.asarray(msg.s, dtype=np.int64)
    if y.shape != base.y.shape or s.shape != base.s.shape or z.shape != y.shape:
        raise WireError("delta: the message and its base differ in length")
    tasks = (y.view(np.int64) != np.ascontiguousarray(base.y, dtype=np.float64).view(np.int64)) | (z != base.z)
    agents = s != base.s
    parts = (_mask(tasks), _mask(agents), y[tasks].astype("<f8"), z[tasks].astype("<i2"), s[agents].astype("<i8"))
    return b"".join(p if isinstance(p, bytes) else p.tobytes() for p in parts)


def _delta(msg: BidMessage, base: bytes, body: bytes, mission: str) -> bytes:
    pack = zlib.compressobj(1, zlib.DEFLATED, -15)  # level 1: nearly level 6's size, twice as fast
    obj = {
        "v": SCHEMA_VERSION,
        "kind": "bid",
        "b": base,  # third, after v and kind: see is_delta
        "mission": mission,
        "sender": int(msg.sender),
        "h": str(msg.heuristic),
        "x": pack.compress(body) + pack.flush(),
    }
    return _pack(obj, MAX_MESSAGE_BYTES)


def encode_delta(msg: BidMessage, base: Base, mission: str) -> bytes:
    """The delta form of ``msg`` against ``base`` (same lengths; :func:`null_base`: the compact
    full), so that the receiver's (y, z, s), and so its digest, are the sender's bit for bit."""
    return _delta(msg, base.id, _changes(msg, base), mission)


def _masks(raw: bytes, n_tasks: int, n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """The two masks at the start of ``raw`` as booleans (padding bits zero)."""
    lt, la = (n_tasks + 7) // 8, (n_agents + 7) // 8
    for name, last, n in (("task", lt - 1, n_tasks), ("agent", lt + la - 1, n_agents)):
        if n % 8 and raw[last] >> (n % 8):
            raise WireError(f"x: bits of the {name} mask past {n} must be zero")
    bits = np.unpackbits(np.frombuffer(raw, dtype=np.uint8, count=lt + la), bitorder="little").view(bool)
    return bits[:n_tasks], bits[8 * lt : 8 * lt + n_agents]


#: Up to this many entries, a range check compares in Python (numpy's reductions cost more on a
#: delta's few changed entries); more, numpy's ``min`` and ``max``.
SMALL = 64


def _within(a: np.ndarray, lo: float, hi: float) -> bool:
    """Whether every entry of ``a`` lies in ``[lo, hi)`` (NaN does not)."""
    if len(a) <= SMALL:
        return all(lo <= v < hi for v in a.tolist())
    return bool(a.min() >= lo and a.max() < hi)  # NaN fails both


def _decode_delta(obj: dict[str, Any], *, mission: str, n_agents: int, n_tasks: int) -> Delta:
    _check_mission(obj, mission)
    sender = _index(obj, "sender", n_agents)
    h = _get_str(obj, "h")
    if h not in HEURISTIC_NAMES:
        raise WireError(f"h: unknown heuristic '{h}'")
    base = _get(obj, "b", bytes)
    if len(base) != BASE_ID_LEN:
        raise WireError(f"b: {len(base)} bytes, expected {BASE_ID_LEN}")
    at = (n_tasks + 7) // 8 + (n_agents + 7) // 8  # where the values start, after the two masks
    raw = inflate(_get(obj, "x", bytes), at + 10 * n_tasks + 8 * n_agents)
    if len(raw) < at:
        raise WireError(f"x: {len(raw)} bytes, shorter than the two masks ({at})")
    tasks, agents = _masks(raw, n_tasks, n_agents)
    ct, ca = int(np.count_nonzero(tasks)), int(np.count_nonzero(agents))
    if len(raw) != at + 10 * ct + 8 * ca:
        raise WireError(f"x: {len(raw)} bytes, expected {at + 10 * ct + 8 * ca} for {ct} tasks, {ca} agents")
    y = np.frombuffer(raw, dtype="<f8", count=ct, offset=at)
    z = np.frombuffer(raw, dtype="<i2", count=ct, offset=at + 8 * ct)
    s = np.frombuffer(raw, dtype="<i8", count=ca, offset=at + 10 * ct)
    if not _within(y, 0.0, math.inf):
        raise WireError("x: bids must be finite and non-negative")
    if not _within(z, -1, n_agents):
        raise WireError(f"x: winners must lie in -1..{n_agents - 1}")
    if not _within(s, 0, MAX_STAMP + 1):
        raise WireError(f"x: timestamps must lie in 0..{MAX_STAMP}")
    return Delta(sender=sender, heuristic=h, base=base, tasks=tasks, y=y, z=z, agents=agents, s=s)


def decode_any(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> BidMessage | Delta:
    """Validate and decode a bid of either form (a map with ``b`` is a delta); raise
    :class:`WireError` on anything wrong, with the checks of :func:`~.wire.decode_bid`."""
    obj = _unpack(data, "bid", MAX_MESSAGE_BYTES)
    if "b" in obj:
        return _decode_delta(obj, mission=mission, n_agents=n_agents, n_tasks=n_tasks)
    return full_bid(obj, mission=mission, n_agents=n_agents, n_tasks=n_tasks)


def apply_delta(base: Base, d: Delta) -> BidMessage:
    """The full bid ``d`` stands for, on its base (the caller checked ``d.base == base.id``)."""
    y, z, s = base.y.copy(), base.z.copy(), base.s.copy()
    y[d.tasks], z[d.tasks], s[d.agents] = d.y, d.z, d.s
    return BidMessage(sender=d.sender, y=y, z=z, s=s, heuristic=d.heuristic)


class Bases:
    """A receiver's bases: per sender, the last full state of it that it delivered (one per agent
    index of the mission, so at most N x (12 M + 8 N) bytes), and the null base."""

    def __init__(self, n_agents: int, n_tasks: int) -> None:
        self.null = null_base(n_agents, n_tasks)
        self.held: dict[int, Base] = {}

    def hold(self, msg: BidMessage) -> None:
        """``msg`` (a full state, as decoded: before any stamp clamping) is its sender's base now."""
        self.held[msg.sender] = base_of(msg)

    def apply(self, d: Delta) -> BidMessage | None:
        """The full bid ``d`` stands for, or None when its base is neither null nor the one held."""
        base = self.null if d.base == NULL_ID else self.held.get(d.sender)
        if base is None or base.id != d.base:
            return None
        return apply_delta(base, d)

    def read(self, data: bytes, *, mission: str) -> BidMessage | None:
        """A bid of any form as a receiver that delivers everything reads it (tools, tests): a
        full state becomes its sender's base, a delta is applied (None: its base is not held)."""
        n_agents, n_tasks = len(self.null.s), len(self.null.y)
        got = decode_any(data, mission=mission, n_agents=n_agents, n_tasks=n_tasks)
        if not isinstance(got, Delta):
            self.hold(got)
            return got
        msg = self.apply(got)
        if msg is not None and got.base == NULL_ID:
            self.hold(msg)
        return msg


class Outbox:
    """A sender's choice between a delta and a compact full, and its base (the last full it sent)."""

    def __init__(self, refresh_s: float = FULL_REFRESH_S, fraction: float = DELTA_FRACTION) -> None:
        self.refresh_s, self.fraction = refresh_s, fraction
        self.base: Base | None = None
        self.null: Base | None = None
        self.base_at = -math.inf
        self.wanted = False  # a receiver asked for a full state
        self.fulls = self.deltas = 0

    def request(self) -> None:
        """A receiver lacks the base: the next bid is a full state."""
        self.wanted = True

    def encode(self, msg: BidMessage, mission: str, now: float) -> tuple[bytes, bool]:
        """The payload to send for ``msg`` at ``now`` and whether it is a full state (the choice
        is made on the uncompressed sizes: both forms compress alike)."""
        if self.null is None or len(self.null.y) != len(msg.y) or len(self.null.s) != len(msg.s):
            self.null = null_base(len(msg.s), len(msg.y))
        full = _changes(msg, self.null)
        base = self.base
        if not self.wanted and base is not None and now - self.base_at < self.refresh_s:
            body = _changes(msg, base)
            if len(body) <= self.fraction * len(full):
                self.deltas += 1
                return _delta(msg, base.id, body, mission), False
        self.base, self.base_at, self.wanted = base_of(msg), now, False
        self.fulls += 1
        return _delta(msg, NULL_ID, full, mission), True


def encode_next(outbox: Outbox, msg: BidMessage, mission: str, now: float) -> bytes:
    """What the daemon puts for ``msg`` (:meth:`Outbox.encode`; one name for tools that wrap it)."""
    return outbox.encode(msg, mission, now)[0]
