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

import msgpack
import numpy as np

from aicbba_daemon.core.cbba import BidMessage, digest

SCHEMA_VERSION = 1
#: Cap on a bid or status message: 100 agents x 1000 tasks is ~13 KB; this allows ~20 000 tasks.
MAX_MESSAGE_BYTES = 256 * 1024
#: Cap on a mission or assignment message (a 200 x 2000 scenario is ~130 KB as msgpack).
MAX_MISSION_BYTES = 1024 * 1024
#: Caps on the maps and lists one message may hold (a 200 x 2000 scenario holds ~4 500): with
#: the size cap they bound what unpacking can allocate.
MAX_CONTAINERS = {"bid": 2, "status": 8, "mission": 65_536, "assignment": 65_536}
MAX_ID_LEN = 256
HEURISTIC_NAMES = ("H1", "H2", "H3", "H4")
#: Ranges of the numeric fields (inclusive).
MAX_STAMP = 2**53  # clock stamps (wall-clock ms, about 285 000 years)
MAX_COUNTER = 2**53
MAX_COUNTERS = 128
MAX_COUNTER_NAME = 160
MAX_ROUNDS = 10**9
MAX_QUIET_MS = 86_400_000
MAX_SEED = 2**63 - 1
#: Mission timing bounds, ms (inclusive): ``dead_ms`` must also be at least 3 x ``period_ms``.
PERIOD_MS = (10.0, 10_000.0)
SETTLE_MS = (10.0, 60_000.0)
DEAD_MS = (30.0, 600_000.0)


class WireError(ValueError):
    """A message that cannot be accepted; ``str(err)`` names the field and the problem."""


class MissionMismatch(WireError):
    """A well-formed message of another mission (``got`` its mission id)."""

    def __init__(self, got: str, expected: str) -> None:
        super().__init__(f"mission: message for mission '{got}', expected '{expected}'")
        self.got = got


# ----------------------------------------------------------------------------- helpers


class _TooMany(Exception):
    pass


def _pack(obj: dict[str, Any], cap: int) -> bytes:
    data = msgpack.packb(obj, use_bin_type=True)
    if len(data) > cap:
        raise WireError(f"size: message of {len(data)} bytes exceeds the cap of {cap}")
    return data


def payload_size(data: Any) -> int:
    """The byte size of a payload (bytes, bytearray or memoryview); -1 for anything else."""
    if isinstance(data, memoryview):
        return data.nbytes
    if isinstance(data, (bytes, bytearray)):
        return len(data)
    return -1


def _unpack(data: bytes, kind: str, cap: int) -> dict[str, Any]:
    """Size-check (before anything is copied or unpacked), unpack with a cap on the number of
    maps and lists, and check version and kind of one message."""
    size = payload_size(data)
    if size < 0:
        raise WireError(f"payload: expected bytes, got {type(data).__name__}")
    if size > cap:
        raise WireError(f"size: message of {size} bytes exceeds the cap of {cap}")
    budget = [MAX_CONTAINERS[kind]]

    def count(x: Any) -> Any:
        budget[0] -= 1
        if budget[0] < 0:
            raise _TooMany
        return x

    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True, list_hook=count, object_hook=count,
                              max_bin_len=cap, max_str_len=cap)
    except _TooMany:
        raise WireError(f"payload: more than {MAX_CONTAINERS[kind]} maps and lists") from None
    except Exception as exc:  # msgpack raises a zoo of exception types
        raise WireError(f"payload: not valid msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise WireError(f"payload: expected a map, got {type(obj).__name__}")
    v = obj.get("v")
    if type(v) is not int or v != SCHEMA_VERSION:
        raise WireError(f"v: unsupported schema version {v!r} (expected the integer {SCHEMA_VERSION})")
    if obj.get("kind") != kind:
        raise WireError(f"kind: expected '{kind}', got {obj.get('kind')!r}")
    return obj


def _get(obj: dict[str, Any], key: str, typ: type | tuple[type, ...]) -> Any:
    """``obj[key]`` checked against ``typ`` (a bool never passes for an int or a float)."""
    if key not in obj:
        raise WireError(f"{key}: missing")
    val = obj[key]
    types = typ if isinstance(typ, tuple) else (typ,)
    if not isinstance(val, types) or (isinstance(val, bool) and bool not in types):
        names = "/".join(t.__name__ for t in types)
        raise WireError(f"{key}: expected {names}, got {type(val).__name__}")
    return val


def _get_str(obj: dict[str, Any], key: str) -> str:
    val = _get(obj, key, str)
    if len(val) > MAX_ID_LEN:
        raise WireError(f"{key}: longer than {MAX_ID_LEN} characters")
    return val


def _get_int(obj: dict[str, Any], key: str, lo: int, hi: int) -> int:
    val = _get(obj, key, int)
    if not lo <= val <= hi:
        raise WireError(f"{key}: {val} out of range {lo}..{hi}")
    return val


def _index(obj: dict[str, Any], key: str, n: int) -> int:
    val = _get(obj, key, int)
    if not 0 <= val < n:
        raise WireError(f"{key}: {val} out of range 0..{n - 1}")
    return val


def _is_index(v: Any, n: int) -> bool:
    return type(v) is int and 0 <= v < n


def _check_mission(obj: dict[str, Any], mission: str) -> None:
    got = _get_str(obj, "mission")
    if got != mission:
        raise MissionMismatch(got, mission)


def _array(obj: dict[str, Any], key: str, dtype: str, n: int) -> np.ndarray:
    raw = _get(obj, key, bytes)
    itemsize = np.dtype(dtype).itemsize
    if len(raw) != n * itemsize:
        raise WireError(f"{key}: {len(raw)} bytes, expected {n} x {itemsize}")
    return np.frombuffer(raw, dtype=dtype).astype(dtype[1:], copy=True)


def _bids_winners(obj: dict[str, Any], n_agents: int, n_tasks: int) -> tuple[np.ndarray, np.ndarray]:
    y = _array(obj, "y", "<f8", n_tasks)
    if not np.all(np.isfinite(y)) or np.any(y < 0):
        raise WireError("y: bids must be finite and non-negative")
    z = _array(obj, "z", "<i4", n_tasks)
    if np.any((z < -1) | (z >= n_agents)):
        raise WireError(f"z: winners must lie in -1..{n_agents - 1}")
    return y, z.astype(np.int32)


def _raw(a: np.ndarray, dtype: str, n: int, name: str) -> bytes:
    arr = np.asarray(a)
    if arr.shape != (n,):
        raise WireError(f"{name}: shape {arr.shape}, expected ({n},)")
    return arr.astype(dtype, copy=False).tobytes()


def bid_size_bound(mission: str, n_agents: int, n_tasks: int) -> int:
    """An upper bound on the size of a valid bid of this mission (anything larger is refused
    before it is stored or unpacked)."""
    return 12 * n_tasks + 8 * n_agents + len(mission.encode()) + 160


# ----------------------------------------------------------------------------- bids


def encode_bid(msg: BidMessage, mission: str) -> bytes:
    """The msgpack form of a bid message of ``mission``."""
    m = len(msg.y)
    obj = {
        "v": SCHEMA_VERSION, "kind": "bid", "mission": mission, "sender": int(msg.sender),
        "h": str(msg.heuristic), "y": _raw(msg.y, "<f8", m, "y"), "z": _raw(msg.z, "<i4", m, "z"),
        "s": _raw(msg.s, "<i8", len(msg.s), "s"),
    }
    return _pack(obj, MAX_MESSAGE_BYTES)


def decode_bid(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> BidMessage:
    """Validate and decode a bid message; raise :class:`WireError` on anything wrong."""
    obj = _unpack(data, "bid", MAX_MESSAGE_BYTES)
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


# ----------------------------------------------------------------------------- mission


@dataclass(frozen=True)
class Mission:
    """What the orchestrator publishes: the scenario, the heuristic policy and the seed.

    ``heuristic`` is ``H1``..``H4`` or ``auto`` (each agent then selects it with the learned model).
    ``fault`` carries the fault-injection and topology settings, applied by each receiver.
    Timing bounds (ms, checked by :func:`decode_mission`): ``period_ms`` in :data:`PERIOD_MS`,
    ``settle_ms`` in :data:`SETTLE_MS`, ``dead_ms`` in :data:`DEAD_MS` and >= 3 periods.
    """

    mission_id: str
    scenario: dict[str, Any]
    algorithm: str = "cbba"
    heuristic: str = "H2"
    seed: int = 0
    fault: dict[str, Any] = field(default_factory=dict)
    settle_ms: float = 100.0
    period_ms: float = 100.0
    dead_ms: float = 1000.0


def encode_mission(m: Mission) -> bytes:
    """The msgpack form of a mission."""
    obj = {"v": SCHEMA_VERSION, "kind": "mission", "mission": m.mission_id, "scenario": m.scenario,
           "algorithm": m.algorithm, "heuristic": m.heuristic, "seed": int(m.seed), "fault": m.fault,
           "settle_ms": float(m.settle_ms), "period_ms": float(m.period_ms), "dead_ms": float(m.dead_ms)}
    return _pack(obj, MAX_MISSION_BYTES)


def _ms(obj: dict[str, Any], key: str, lo: float, hi: float) -> float:
    val = float(_get(obj, key, (int, float)))
    if not (math.isfinite(val) and lo <= val <= hi):
        raise WireError(f"{key}: {val!r} out of range {lo:g}..{hi:g} ms")
    return val


def decode_mission(data: bytes) -> Mission:
    """Validate and decode a mission (the scenario itself is validated by the model loader, the
    fault settings by the agent that applies them)."""
    obj = _unpack(data, "mission", MAX_MISSION_BYTES)
    algorithm = _get_str(obj, "algorithm")
    if algorithm not in ("cbba", "ai-cbba"):
        raise WireError(f"algorithm: unknown '{algorithm}'")
    heuristic = _get_str(obj, "heuristic")
    if heuristic not in HEURISTIC_NAMES + ("auto",):
        raise WireError(f"heuristic: unknown '{heuristic}'")
    period = _ms(obj, "period_ms", *PERIOD_MS)
    settle = _ms(obj, "settle_ms", *SETTLE_MS)
    dead = _ms(obj, "dead_ms", max(DEAD_MS[0], 3 * period), DEAD_MS[1])
    return Mission(mission_id=_get_str(obj, "mission"), scenario=_get(obj, "scenario", dict),
                   algorithm=algorithm, heuristic=heuristic, seed=_get_int(obj, "seed", 0, MAX_SEED),
                   fault=_get(obj, "fault", dict), settle_ms=settle, period_ms=period, dead_ms=dead)


# ----------------------------------------------------------------------------- status


@dataclass(frozen=True, eq=False)
class Status:
    """An agent's progress report: its (y, z) and their digest, rounds, settlement, counters, path.

    ``path`` is the agent's tasks (indices) in execution order: exactly the tasks whose winner in
    ``z`` is the agent. ``y`` (M float64) and ``z`` (M int32, -1 = none) are the agent's view of
    the winning bids and winners, ``digest`` their hash: equal digests mean agreement, and an
    agreed (y, z) determines the assignment. ``quiet_ms`` is how long ago (on the sender's clock,
    so no clock sync is needed) its state last changed; ``live`` the agents it believes alive.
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
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Status):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) if f.name in ("y", "z")
                   else getattr(self, f.name) == getattr(other, f.name) for f in fields(self))


def encode_status(st: Status) -> bytes:
    """The msgpack form of a status report."""
    m = len(st.y)
    obj = {"v": SCHEMA_VERSION, "kind": "status", "mission": st.mission_id, "agent": st.agent,
           "index": int(st.index), "digest": st.digest, "rounds": int(st.rounds),
           "settled": bool(st.settled), "h": st.heuristic, "path": [int(j) for j in st.path],
           "counters": {k: int(v) for k, v in st.counters.items()}, "quiet_ms": int(st.quiet_ms),
           "live": [int(i) for i in st.live], "y": _raw(st.y, "<f8", m, "y"), "z": _raw(st.z, "<i4", m, "z")}
    return _pack(obj, MAX_MESSAGE_BYTES)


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
    return Status(mission_id=mission, agent=_get_str(obj, "agent"), index=index, digest=dig,
                  rounds=_get_int(obj, "rounds", 0, MAX_ROUNDS), settled=_get(obj, "settled", bool),
                  heuristic=h, path=tuple(path), counters=_counters(obj),
                  quiet_ms=_get_int(obj, "quiet_ms", 0, MAX_QUIET_MS), live=tuple(live), y=y, z=z)


# ----------------------------------------------------------------------------- assignment


def encode_assignment(mission: str, result: dict[str, Any]) -> bytes:
    """The final assignment (the contract's result document) as published by the orchestrator."""
    return _pack({"v": SCHEMA_VERSION, "kind": "assignment", "mission": mission, "result": result},
                 MAX_MISSION_BYTES)


def decode_assignment(data: bytes, *, mission: str) -> dict[str, Any]:
    """Validate and decode a final assignment; returns the result document."""
    obj = _unpack(data, "assignment", MAX_MISSION_BYTES)
    _check_mission(obj, mission)
    result = _get(obj, "result", dict)
    if not isinstance(result.get("assignment"), dict):
        raise WireError("result.assignment: missing or not a map")
    return result
