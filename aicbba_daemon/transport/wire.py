"""Wire messages of the swarm protocol (docs/protocol.md): msgpack maps with a schema version.

Every message is a msgpack map carrying ``v`` (the schema version) and ``kind``. Arrays travel
as raw little-endian bytes (float64 bids, int32 winners, int64 timestamps). Decoding checks
everything (size cap, types, version, mission, lengths, value ranges) and raises
:class:`WireError` on anything wrong, so a receiver counts and drops a bad message instead of
crashing or corrupting its state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

try:  # the engine's message type; a same-shaped stand-in until it lands
    from aicbba_daemon.core.cbba import BidMessage
except ImportError:  # pragma: no cover - only before the engine exists

    @dataclass(frozen=True)
    class BidMessage:  # type: ignore[no-redef]
        """Stand-in with the engine's BidMessage fields."""

        sender: int
        y: np.ndarray
        z: np.ndarray
        s: np.ndarray
        heuristic: str


SCHEMA_VERSION = 1
#: Cap on a bid or status message: 100 agents x 1000 tasks is ~13 KB; this allows ~20 000 tasks.
MAX_MESSAGE_BYTES = 256 * 1024
#: Cap on a mission message (it carries the whole scenario as JSON).
MAX_MISSION_BYTES = 16 * 1024 * 1024
MAX_ID_LEN = 256
HEURISTIC_NAMES = ("H1", "H2", "H3", "H4")


class WireError(ValueError):
    """A message that cannot be accepted; ``str(err)`` names the field and the problem."""


# ----------------------------------------------------------------------------- helpers


def _pack(obj: dict[str, Any], cap: int) -> bytes:
    data = msgpack.packb(obj, use_bin_type=True)
    if len(data) > cap:
        raise WireError(f"size: message of {len(data)} bytes exceeds the cap of {cap}")
    return data


def _unpack(data: bytes, kind: str, cap: int) -> dict[str, Any]:
    """Size-check, unpack and check version and kind of one message."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"payload: expected bytes, got {type(data).__name__}")
    if len(data) > cap:
        raise WireError(f"size: message of {len(data)} bytes exceeds the cap of {cap}")
    try:
        obj = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises a zoo of exception types
        raise WireError(f"payload: not valid msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise WireError(f"payload: expected a map, got {type(obj).__name__}")
    if obj.get("v") != SCHEMA_VERSION:
        raise WireError(f"v: unsupported schema version {obj.get('v')!r} (expected {SCHEMA_VERSION})")
    if obj.get("kind") != kind:
        raise WireError(f"kind: expected '{kind}', got {obj.get('kind')!r}")
    return obj


def _get(obj: dict[str, Any], key: str, typ: type | tuple[type, ...]) -> Any:
    """``obj[key]`` checked against ``typ`` (a bool never passes for an int)."""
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


def _index(obj: dict[str, Any], key: str, n: int) -> int:
    val = _get(obj, key, int)
    if not 0 <= val < n:
        raise WireError(f"{key}: {val} out of range 0..{n - 1}")
    return val


def _is_index(v: Any, n: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n


def _check_mission(obj: dict[str, Any], mission: str) -> None:
    got = _get_str(obj, "mission")
    if got != mission:
        raise WireError(f"mission: message for mission '{got}', expected '{mission}'")


def _array(obj: dict[str, Any], key: str, dtype: str, n: int) -> np.ndarray:
    raw = _get(obj, key, bytes)
    itemsize = np.dtype(dtype).itemsize
    if len(raw) != n * itemsize:
        raise WireError(f"{key}: {len(raw)} bytes, expected {n} x {itemsize}")
    return np.frombuffer(raw, dtype=dtype).astype(dtype[1:], copy=True)


def _raw(a: np.ndarray, dtype: str, n: int, name: str) -> bytes:
    arr = np.asarray(a)
    if arr.shape != (n,):
        raise WireError(f"{name}: shape {arr.shape}, expected ({n},)")
    return arr.astype(dtype, copy=False).tobytes()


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
    y = _array(obj, "y", "<f8", n_tasks)
    if not np.all(np.isfinite(y)) or np.any(y < 0):
        raise WireError("y: bids must be finite and non-negative")
    z = _array(obj, "z", "<i4", n_tasks)
    if np.any((z < -1) | (z >= n_agents)):
        raise WireError(f"z: winners must lie in -1..{n_agents - 1}")
    s = _array(obj, "s", "<i8", n_agents)
    if np.any(s < 0):
        raise WireError("s: timestamps must be non-negative")
    return BidMessage(sender=sender, y=y, z=z.astype(np.int32), s=s, heuristic=h)


# ----------------------------------------------------------------------------- mission


@dataclass(frozen=True)
class Mission:
    """What the orchestrator publishes: the scenario, the heuristic policy and the seed.

    ``heuristic`` is ``H1``..``H4`` or ``auto`` (each agent then selects it with the learned model).
    ``fault`` carries the fault-injection and topology settings, applied by each receiver.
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


def _pos_float(obj: dict[str, Any], key: str) -> float:
    val = float(_get(obj, key, (int, float)))
    if not math.isfinite(val) or val <= 0:
        raise WireError(f"{key}: must be a positive number")
    return val


def decode_mission(data: bytes) -> Mission:
    """Validate and decode a mission (the scenario itself is validated by the model loader)."""
    obj = _unpack(data, "mission", MAX_MISSION_BYTES)
    algorithm = _get_str(obj, "algorithm")
    if algorithm not in ("cbba", "ai-cbba"):
        raise WireError(f"algorithm: unknown '{algorithm}'")
    heuristic = _get_str(obj, "heuristic")
    if heuristic not in HEURISTIC_NAMES + ("auto",):
        raise WireError(f"heuristic: unknown '{heuristic}'")
    return Mission(mission_id=_get_str(obj, "mission"), scenario=_get(obj, "scenario", dict),
                   algorithm=algorithm, heuristic=heuristic, seed=_get(obj, "seed", int),
                   fault=_get(obj, "fault", dict), settle_ms=_pos_float(obj, "settle_ms"),
                   period_ms=_pos_float(obj, "period_ms"), dead_ms=_pos_float(obj, "dead_ms"))


# ----------------------------------------------------------------------------- status


@dataclass(frozen=True)
class Status:
    """An agent's progress report: digest of (y, z), rounds, settlement, counters and its path.

    ``path`` is the agent's tasks (indices) in execution order; once every live agent is settled
    on the same digest the paths together are the final assignment. ``quiet_ms`` is how long ago
    (on the sender's clock, so no clock sync is needed) its state last changed; ``live`` the
    agents it believes alive.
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


def encode_status(st: Status) -> bytes:
    """The msgpack form of a status report."""
    obj = {"v": SCHEMA_VERSION, "kind": "status", "mission": st.mission_id, "agent": st.agent,
           "index": int(st.index), "digest": st.digest, "rounds": int(st.rounds),
           "settled": bool(st.settled), "h": st.heuristic, "path": [int(j) for j in st.path],
           "counters": {k: int(v) for k, v in st.counters.items()}, "quiet_ms": int(st.quiet_ms),
           "live": [int(i) for i in st.live]}
    return _pack(obj, MAX_MESSAGE_BYTES)


def decode_status(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> Status:
    """Validate and decode a status report of ``mission``."""
    obj = _unpack(data, "status", MAX_MESSAGE_BYTES)
    _check_mission(obj, mission)
    path = _get(obj, "path", list)
    if len(path) > n_tasks or not all(_is_index(j, n_tasks) for j in path) or len(set(path)) != len(path):
        raise WireError("path: must be distinct task indices in range")
    counters = _get(obj, "counters", dict)
    if len(counters) > 64 or not all(isinstance(k, str) and isinstance(v, int) for k, v in counters.items()):
        raise WireError("counters: must map names to integers")
    rounds = _get(obj, "rounds", int)
    if rounds < 0:
        raise WireError("rounds: must be >= 0")
    live = _get(obj, "live", list)
    if len(live) > n_agents or not all(_is_index(i, n_agents) for i in live):
        raise WireError("live: must be agent indices in range")
    return Status(mission_id=mission, agent=_get_str(obj, "agent"), index=_index(obj, "index", n_agents),
                  digest=_get_str(obj, "digest"), rounds=rounds, settled=_get(obj, "settled", bool),
                  heuristic=_get_str(obj, "h"), path=tuple(path), counters=dict(counters),
                  quiet_ms=_get(obj, "quiet_ms", int), live=tuple(live))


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
