"""Wire messages of the swarm protocol (docs/protocol.md): msgpack maps with a schema version.

Every message is a msgpack map carrying ``v`` (the schema version, the integer 1) and ``kind``.
Arrays travel as raw little-endian bytes (float64 bids, int32 winners, int64 timestamps).
Decoding checks everything (size cap before anything is unpacked, a cap on the number of maps
and lists, types, version, mission, lengths, value ranges) and raises :class:`WireError` on
anything wrong, so a receiver counts and drops a bad message instead of crashing or corrupting
its state. A message of another mission raises :class:`MissionMismatch` (a WireError), so a
receiver can tell a late message of an earlier mission from an invalid one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from aicbba_daemon.core.cbba import BidMessage, digest

from .missions import MAX_RETIRED, REPLAN_DEFAULT, Mission, check_replan, decode_mission, encode_mission
from .wirebase import (
    DEAD_MS,
    HEURISTIC_NAMES,
    MAX_ASSIGNMENT_BYTES,
    MAX_CONTAINERS,
    MAX_COUNTER,
    MAX_COUNTER_NAME,
    MAX_COUNTERS,
    MAX_ID_LEN,
    MAX_MESSAGE_BYTES,
    MAX_MISSION_AGENTS,
    MAX_MISSION_BYTES,
    MAX_MISSION_TASKS,
    MAX_QUIET_MS,
    MAX_ROUNDS,
    MAX_SEED,
    MAX_STAMP,
    PERIOD_MS,
    SCHEMA_VERSION,
    SETTLE_MS,
    MissionMismatch,
    WireError,
    _array,
    _bids_winners,
    _check_mission,
    _get,
    _get_int,
    _get_str,
    _index,
    _is_index,
    _pack,
    _raw,
    _unpack,
    bid_size_bound,
    deflate,
    inflate,
    payload_size,
)

__all__ = [
    "DEAD_MS",
    "HEURISTIC_NAMES",
    "MAX_ASSIGNMENT_BYTES",
    "MAX_CONTAINERS",
    "MAX_COUNTER",
    "MAX_COUNTERS",
    "MAX_COUNTER_NAME",
    "MAX_ID_LEN",
    "MAX_MESSAGE_BYTES",
    "MAX_MISSION_AGENTS",
    "MAX_MISSION_BYTES",
    "MAX_MISSION_TASKS",
    "MAX_QUIET_MS",
    "MAX_ROUNDS",
    "MAX_SEED",
    "MAX_STAMP",
    "MAX_RETIRED",
    "Mission",
    "REPLAN_DEFAULT",
    "MissionMismatch",
    "PERIOD_MS",
    "SCHEMA_VERSION",
    "SETTLE_MS",
    "Status",
    "WireError",
    "bid_size_bound",
    "check_replan",
    "decode_assignment",
    "decode_bid",
    "decode_mission",
    "decode_status",
    "encode_assignment",
    "encode_bid",
    "encode_mission",
    "encode_status",
    "full_bid",
    "payload_size",
]


# ----------------------------------------------------------------------------- bids


def encode_bid(msg: BidMessage, mission: str) -> bytes:
    """The msgpack form of a bid message of ``mission``."""
    m = len(msg.y)
    obj = {
        "v": SCHEMA_VERSION,
        "kind": "bid",
        "mission": mission,
        "sender": int(msg.sender),
        "h": str(msg.heuristic),
        "y": _raw(msg.y, "<f8", m, "y"),
        "z": _raw(msg.z, "<i4", m, "z"),
        "s": _raw(msg.s, "<i8", len(msg.s), "s"),
    }
    return _pack(obj, MAX_MESSAGE_BYTES)


def decode_bid(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> BidMessage:
    """Validate and decode a bid message; raise :class:`WireError` on anything wrong.

    A well-formed bid takes the fast path: the same checks as :func:`_decode_bid_checked` as a
    few plain comparisons and one min/max per array (every agent decodes every neighbour's bids,
    about 800 per agent in a 50 x 200 swarm). Anything the fast path does not accept goes
    through the checked path, which raises the error naming the field."""
    return full_bid(_unpack(data, "bid", MAX_MESSAGE_BYTES), mission=mission, n_agents=n_agents, n_tasks=n_tasks)


def full_bid(obj: dict[str, Any], *, mission: str, n_agents: int, n_tasks: int) -> BidMessage:
    """An unpacked full bid (see :func:`decode_bid`), decoded and checked."""
    g = obj.get
    mid, sender, h, yb, zb, sb = g("mission"), g("sender"), g("h"), g("y"), g("z"), g("s")
    if (
        type(mid) is str
        and mid == mission
        and type(sender) is int
        and 0 <= sender < n_agents
        and type(h) is str
        and h in HEURISTIC_NAMES
        and type(yb) is bytes
        and type(zb) is bytes
        and type(sb) is bytes
        and len(yb) == 8 * n_tasks
        and len(zb) == 4 * n_tasks
        and len(sb) == 8 * n_agents
        and n_tasks > 0
    ):
        y = np.frombuffer(yb, dtype="<f8").astype(np.float64)
        z = np.frombuffer(zb, dtype="<i4").astype(np.int32)
        s = np.frombuffer(sb, dtype="<i8").astype(np.int64)
        # NaN fails every comparison, so these also refuse NaN bids
        if (
            y.min() >= 0.0
            and y.max() < math.inf
            and z.min() >= -1
            and z.max() < n_agents
            and s.min() >= 0
            and s.max() <= MAX_STAMP
        ):
            return BidMessage(sender=sender, y=y, z=z, s=s, heuristic=h)
    return _decode_bid_checked(obj, mission=mission, n_agents=n_agents, n_tasks=n_tasks)


def _decode_bid_checked(obj: dict[str, Any], *, mission: str, n_agents: int, n_tasks: int) -> BidMessage:
    """Decode an unpacked bid field by field, raising the :class:`WireError` that names the first
    bad field."""
    _check_mission(obj, mission)
    sender = _index(obj, "sender", n_agents)
    h = _get_str(obj, "h")
    if h not in HEURISTIC_NAMES:
        raise WireError(f"h: unknown heuristic '{h}'")
    y, z = _bids_winners(obj, n_agents, n_tasks)
    s = _array(obj, "s", "<i8", n_agents)
    if np.any((s < 0) | (s > MAX_STAMP)):
        raise WireError(f"s: timestamps must lie in 0..{MAX_STAMP}")
    return BidMessage(sender=sender, y=y, z=z, s=s, heuristic=h)


# ----------------------------------------------------------------------------- status


@dataclass(frozen=True, eq=False, kw_only=True)
class Status:
    """An agent's progress report: its (y, z) and their digest, rounds, settlement, counters, path.

    ``path`` is the agent's tasks (indices) in execution order: exactly the tasks whose winner in
    ``z`` is the agent. ``y`` (M float64) and ``z`` (M int32, -1 = none) are the agent's view of
    the winning bids and winners, ``digest`` their hash: equal digests mean agreement, and an
    agreed (y, z) determines the assignment. ``quiet_ms`` is how long ago (on the sender's clock,
    so no clock sync is needed) its state last changed; ``live`` the agents it believes alive;
    ``rev`` counts the agent's statuses in this mission (its beats carry the latest).
    """

    mission_id: str
    agent: str
    index: int
    digest: str
    rounds: int
    settled: bool
    heuristic: str
    path: tuple[int, ...] = ()
    counters: dict[str, int] = field(default_factory=dict)
    quiet_ms: int = 0
    live: tuple[int, ...] = ()
    rev: int = 0
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Status):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            if f.name in ("y", "z")
            else getattr(self, f.name) == getattr(other, f.name)
            for f in fields(self)
        )


def encode_status(st: Status, compact: bool = True) -> bytes:
    """The msgpack form of a status report: compact (the whole status as one raw DEFLATE stream
    in ``x``, about half the size at 10 x 50), or plain (``compact=False``; both are read)."""
    m = len(st.y)
    obj = {
        "v": SCHEMA_VERSION,
        "kind": "status",
        "mission": st.mission_id,
        "agent": st.agent,
        "index": int(st.index),
        "digest": st.digest,
        "rounds": int(st.rounds),
        "settled": bool(st.settled),
        "h": st.heuristic,
        "path": [int(j) for j in st.path],
        "counters": {k: int(v) for k, v in st.counters.items()},
        "quiet_ms": int(st.quiet_ms),
        "live": [int(i) for i in st.live],
        "rev": int(st.rev),
        "y": _raw(st.y, "<f8", m, "y"),
        "z": _raw(st.z, "<i4", m, "z"),
    }
    if not compact:
        return _pack(obj, MAX_MESSAGE_BYTES)
    body = deflate(_pack(obj, MAX_MESSAGE_BYTES))  # the whole status, compressed (docs/protocol.md)
    return _pack({"v": SCHEMA_VERSION, "kind": "status", "mission": st.mission_id, "x": body}, MAX_MESSAGE_BYTES)


def _counters(obj: dict[str, Any]) -> dict[str, int]:
    counters = _get(obj, "counters", dict)
    if len(counters) > MAX_COUNTERS:
        raise WireError(f"counters: more than {MAX_COUNTERS} entries")
    for k, v in counters.items():
        if not isinstance(k, str) or len(k) > MAX_COUNTER_NAME:
            raise WireError(f"counters: names must be strings of at most {MAX_COUNTER_NAME} characters")
        if type(v) is not int or not 0 <= v <= MAX_COUNTER:
            raise WireError(f"counters: '{k[:40]}' must be an integer in 0..{MAX_COUNTER}")
    return dict(counters)


def decode_status(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> Status:
    """Validate and decode a status report of ``mission``: ranges, the digest of (y, z), and the
    path against z (the path's tasks are exactly those whose winner is the reporting agent)."""
    obj = _unpack(data, "status", MAX_MESSAGE_BYTES)
    if "x" in obj:  # the compact form: the plain status inside, checked as one
        _check_mission(obj, mission)
        obj = _unpack(inflate(_get(obj, "x", bytes), MAX_MESSAGE_BYTES), "status", MAX_MESSAGE_BYTES)
    _check_mission(obj, mission)
    index = _index(obj, "index", n_agents)
    path = _get(obj, "path", list)
    if len(path) > n_tasks or not all(_is_index(j, n_tasks) for j in path) or len(set(path)) != len(path):
        raise WireError("path: must be distinct task indices in range")
    live = _get(obj, "live", list)
    if len(live) > n_agents or not all(_is_index(i, n_agents) for i in live) or len(set(live)) != len(live):
        raise WireError("live: must be distinct agent indices in range")
    h = _get_str(obj, "h")
    if h not in HEURISTIC_NAMES:
        raise WireError(f"h: unknown heuristic '{h}'")
    y, z = _bids_winners(obj, n_agents, n_tasks)
    dig = _get_str(obj, "digest")
    if dig != digest(BidMessage(index, y, z, np.zeros(0, dtype=np.int64), h)):
        raise WireError("digest: does not match (y, z)")
    if set(path) != set(np.flatnonzero(z == index).tolist()):
        raise WireError("path: must hold exactly the tasks whose winner in z is the agent")
    return Status(
        mission_id=mission,
        agent=_get_str(obj, "agent"),
        index=index,
        digest=dig,
        rounds=_get_int(obj, "rounds", 0, MAX_ROUNDS),
        settled=_get(obj, "settled", bool),
        heuristic=h,
        path=tuple(path),
        counters=_counters(obj),
        quiet_ms=_get_int(obj, "quiet_ms", 0, MAX_QUIET_MS),
        live=tuple(live),
        rev=_get_int(obj, "rev", 0, MAX_ROUNDS),
        y=y,
        z=z,
    )


# ----------------------------------------------------------------------------- assignment


def encode_assignment(mission: str, result: dict[str, Any]) -> bytes:
    """The final assignment (the contract's result document) as published by the orchestrator."""
    return _pack(
        {"v": SCHEMA_VERSION, "kind": "assignment", "mission": mission, "result": result}, MAX_ASSIGNMENT_BYTES
    )


def decode_assignment(data: bytes, *, mission: str) -> dict[str, Any]:
    """Validate and decode a final assignment; returns the result document."""
    obj = _unpack(data, "assignment", MAX_ASSIGNMENT_BYTES)
    _check_mission(obj, mission)
    result = _get(obj, "result", dict)
    if not isinstance(result.get("assignment"), dict):
        raise WireError("result.assignment: missing or not a map")
    return result
