"""The checking half of the wire format (:mod:`.wire`): caps, ranges, errors, and the helpers
every decoder uses. Sizes are checked before anything is copied or unpacked, and unpacking
itself is capped in the number of maps and lists it may build."""

from __future__ import annotations

import zlib
from typing import Any

import msgpack
import numpy as np

from ..core.stamps import MAX_STAMP as _MAX_STAMP

SCHEMA_VERSION = 1
#: Cap on a bid or status message: 100 agents x 1000 tasks is ~13 KB; this allows ~20 000 tasks.
MAX_MESSAGE_BYTES = 256 * 1024
#: Cap on a mission (the largest the agents take, 256 x 700, is ~60 KB as msgpack).
MAX_MISSION_BYTES = 256 * 1024
#: Cap on an assignment (the result document with its metrics).
MAX_ASSIGNMENT_BYTES = 1024 * 1024
#: Caps on the maps and lists one message may hold (a 256 x 700 scenario holds ~1 900): with
#: the size cap they bound what unpacking can allocate.
MAX_CONTAINERS = {
    "bid": 2,
    "status": 8,
    "mission": 16_384,
    "assignment": 16_384,
    "beat": 1,
    "ask": 2,
    "phase": 2_048,
}
#: Caps on the length of one list (refused at its header, before it is allocated) and one map.
MAX_ARRAY_LEN = {
    "bid": 16,
    "status": 65_536,
    "mission": 16_384,
    "assignment": 16_384,
    "beat": 0,
    "ask": 256,
    "phase": 1_024,
}
MAX_MAP_LEN = 4096
MAX_ID_LEN = 256
HEURISTIC_NAMES = ("H1", "H2", "H3", "H4")
#: Ranges of the numeric fields (inclusive).
MAX_STAMP = _MAX_STAMP  # clock stamps (wall-clock ms, about 285 000 years; core/stamps.py)
MAX_COUNTER = 2**53
MAX_COUNTERS = 128
MAX_COUNTER_NAME = 160
MAX_ROUNDS = 10**9
MAX_QUIET_MS = 86_400_000
MAX_SEED = 2**63 - 1
#: The largest mission an agent daemon takes: its task-to-task distances alone are M x M
#: float64, built through an M x M x dim temporary, and an agent must stay under 80 MB resident
#: (measured peaks over the idle agent: 500 tasks +10 MB, 700 +17 MB, 1000 +34 MB).
MAX_MISSION_TASKS = 700
MAX_MISSION_AGENTS = 256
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
        obj = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=True,
            list_hook=count,
            object_hook=count,
            max_bin_len=cap,
            max_str_len=cap,
            max_array_len=MAX_ARRAY_LEN[kind],
            max_map_len=MAX_MAP_LEN,
            max_ext_len=0,
        )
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
    before it is stored or unpacked), of either form: a full bid holds 12 bytes per task and 8 per
    agent, a delta at most 10 1/8 per task and 8 1/8 per agent (docs/protocol.md, "bid")."""
    return 12 * n_tasks + 9 * n_agents + len(mission.encode()) + 200


def deflate(raw: bytes) -> bytes:
    """``raw`` as one raw DEFLATE stream (level 1: nearly level 6's size, twice as fast)."""
    pack = zlib.compressobj(1, zlib.DEFLATED, -15)
    return pack.compress(raw) + pack.flush()


def inflate(blob: bytes, limit: int, field: str = "x") -> bytes:
    """``blob`` inflated (raw DEFLATE), refused past ``limit`` bytes out, when not one complete
    stream, or with bytes after it (the work is bounded by the limit, whatever the input)."""
    unpack = zlib.decompressobj(-15)
    try:
        raw = unpack.decompress(blob, limit + 1)
    except zlib.error:
        raise WireError(f"{field}: not a valid DEFLATE stream") from None
    if len(raw) > limit or unpack.unconsumed_tail:
        raise WireError(f"{field}: inflates past {limit} bytes")
    if not unpack.eof or unpack.unused_data:
        raise WireError(f"{field}: not one complete DEFLATE stream")
    return raw
