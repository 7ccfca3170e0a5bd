"""The two small messages of the quiet protocol (docs/protocol.md, "beat" and "ask").

A **beat** is an agent's heartbeat and digest, sent every ``beat_ms`` whatever else it sends:
its mission, its index, the digest of its (y, z) (the status digest), the revision of its last
status and its own newest clock stamp. Neighbours compare the digest with their own (a
difference makes them re-send their full bid, so a lost bid is repaired without periodic full
re-sends), everyone counts it as the sender's heartbeat, and the orchestrator learns from the
revision that it missed a status; a beat's ``w`` names the agents whose latest full bid (the
base of their deltas, :mod:`.deltas`) the sender lacks: they send one. An **ask** is the
orchestrator's request for the statuses of some agents (all of them when the list is empty).
Both are decoded with the same checks as the other messages (``wirebase``): a bad one raises
:class:`WireError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .wirebase import (
    MAX_ROUNDS,
    MAX_STAMP,
    SCHEMA_VERSION,
    WireError,
    _check_mission,
    _get,
    _get_int,
    _get_str,
    _index,
    _is_index,
    _pack,
    _unpack,
)

#: A beat is about 90 bytes; the cap leaves room for a mission id of 256 characters.
MAX_BEAT_BYTES = 512
#: An ask lists at most 256 agents (the mission cap) in about 1 KB.
MAX_ASK_BYTES = 2048
DIGEST_LEN = 16


@dataclass(frozen=True, kw_only=True)
class Beat:
    """Agent ``sender``'s heartbeat in ``mission_id``: ``digest`` of its (y, z), ``rev`` of its last
    status (0: none yet), ``stamp`` its own newest clock stamp, ``want`` the agents (indices,
    ascending) whose full bid it asks for."""

    mission_id: str
    sender: int
    digest: str
    rev: int
    stamp: int
    want: tuple[int, ...] = ()


def encode_beat(b: Beat) -> bytes:
    """The msgpack form of a beat."""
    obj = {
        "v": SCHEMA_VERSION,
        "kind": "beat",
        "mission": b.mission_id,
        "sender": int(b.sender),
        "d": b.digest,
        "rev": int(b.rev),
        "s": int(b.stamp),
    }
    if b.want:  # one bit per agent, only when it asks (a bitmap of N bits)
        bits = np.zeros(max(b.want) + 1, dtype=bool)
        bits[list(b.want)] = True
        obj["w"] = np.packbits(bits, bitorder="little").tobytes()
    return _pack(obj, MAX_BEAT_BYTES)


def _want(obj: dict, n_agents: int) -> tuple[int, ...]:
    """The optional ``w``: a bitmap of at most N bits, none set past N-1."""
    if "w" not in obj:
        return ()
    raw = _get(obj, "w", bytes)
    if len(raw) > (n_agents + 7) // 8:
        raise WireError(f"w: {len(raw)} bytes, more than {(n_agents + 7) // 8} for {n_agents} agents")
    bits = np.flatnonzero(np.unpackbits(np.frombuffer(raw, dtype=np.uint8), bitorder="little"))
    if len(bits) and bits[-1] >= n_agents:
        raise WireError(f"w: agent {bits[-1]} out of range 0..{n_agents - 1}")
    return tuple(int(i) for i in bits)


def decode_beat(data: bytes, *, mission: str, n_agents: int) -> Beat:
    """Validate and decode a beat of ``mission`` (another mission: :class:`MissionMismatch`)."""
    obj = _unpack(data, "beat", MAX_BEAT_BYTES)
    _check_mission(obj, mission)
    d = _get_str(obj, "d")
    if len(d) != DIGEST_LEN or any(c not in "0123456789abcdef" for c in d):
        raise WireError(f"d: must be {DIGEST_LEN} lowercase hex digits")
    return Beat(
        mission_id=mission,
        sender=_index(obj, "sender", n_agents),
        digest=d,
        rev=_get_int(obj, "rev", 0, MAX_ROUNDS),
        stamp=_get_int(obj, "s", 0, MAX_STAMP),
        want=_want(obj, n_agents),
    )


def encode_ask(mission: str, agents: tuple[int, ...] = ()) -> bytes:
    """The orchestrator's request for the statuses of ``agents`` (indices; empty: every agent)."""
    obj = {"v": SCHEMA_VERSION, "kind": "ask", "mission": mission, "agents": [int(i) for i in agents]}
    return _pack(obj, MAX_ASK_BYTES)


def decode_ask(data: bytes, *, mission: str, n_agents: int) -> tuple[int, ...]:
    """Validate and decode an ask of ``mission``: the agents asked (empty: every agent)."""
    obj = _unpack(data, "ask", MAX_ASK_BYTES)
    _check_mission(obj, mission)
    agents = _get(obj, "agents", list)
    if len(agents) > n_agents or not all(_is_index(i, n_agents) for i in agents):
        raise WireError("agents: must be agent indices in range")
    return tuple(agents)
