"""The improvement phase's message (docs/protocol.md, "phase"): msgpack on ``phase/<agent>``.

``{"v": 1, "kind": "phase", "mission": ID, "key": K, "agent": i, "round": r, "final": f|nil,
"path": [j...], "bids": [{"round": r', "agent": i, "bid": nil|{"kind", "gain", "tasks",
"changes"}}]}``: agent ``i``'s agreed path and its bids of its last (at most two) rounds of the
phase that started from the agreed state ``K`` names (``session/phase.py``), and its final round
once it ended. Decoding checks the size
cap first, then every field's type and range against the mission's agents and tasks; whether a
bid's paths are feasible and gain what they claim is the receiver's check (``algorithms/phase.py``,
``verify``).
"""

from __future__ import annotations

import math
from typing import Any

from .wirebase import (
    MAX_ROUNDS,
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

#: A phase message holds two bids of a few short paths: 64 KiB is far above any.
MAX_PHASE_BYTES = 64 * 1024
#: At most this many agents' paths in one bid (a move touches a few agents).
MAX_CHANGES = 16
MAX_KIND_LEN = 16


def encode_phase(mission: str, msg: dict[str, Any]) -> bytes:
    """The wire form of :meth:`~aicbba_daemon.session.phase.PhaseRound.message`'s ``msg``."""
    obj = {"v": SCHEMA_VERSION, "kind": "phase", "mission": mission, **msg}
    return _pack(obj, MAX_PHASE_BYTES)


def _tasks(val: Any, n_tasks: int, field: str) -> list[int]:
    # every element an int (not a bool: ``type is int``) within 0..n_tasks-1, checked at C speed
    if (
        not isinstance(val, list)
        or len(val) > n_tasks
        or (val and (set(map(type, val)) != {int} or min(val) < 0 or max(val) >= n_tasks))
    ):
        raise WireError(f"{field}: must be a list of at most {n_tasks} task indices")
    return val


def _bid(doc: Any, n_agents: int, n_tasks: int) -> dict[str, Any] | None:
    if doc is None:
        return None
    if not isinstance(doc, dict):
        raise WireError("bids.bid: expected a map or nil")
    kind = _get_str(doc, "kind")
    if not kind or len(kind) > MAX_KIND_LEN:
        raise WireError(f"bids.bid.kind: must be 1..{MAX_KIND_LEN} characters")
    gain = float(_get(doc, "gain", (int, float)))
    if not math.isfinite(gain):
        raise WireError("bids.bid.gain: must be finite")
    changes = _get(doc, "changes", list)
    if not 1 <= len(changes) <= min(MAX_CHANGES, n_agents):
        raise WireError(f"bids.bid.changes: must hold 1..{min(MAX_CHANGES, n_agents)} agents' paths")
    for ch in changes:
        if not (isinstance(ch, list) and len(ch) == 2 and _is_index(ch[0], n_agents)):
            raise WireError("bids.bid.changes: each must be [agent index, path]")
        _tasks(ch[1], n_tasks, "bids.bid.changes")
    return {
        "kind": kind,
        "gain": gain,
        "tasks": _tasks(doc.get("tasks"), n_tasks, "bids.bid.tasks"),
        "changes": changes,
    }


def decode_phase(data: bytes, *, mission: str, n_agents: int, n_tasks: int) -> dict[str, Any]:
    """Validate and decode a phase message of ``mission`` (:class:`~.wirebase.MissionMismatch`
    for a well-formed one of another mission): the message :class:`PhaseRound` reads."""
    obj = _unpack(data, "phase", MAX_PHASE_BYTES)
    _check_mission(obj, mission)
    agent = _index(obj, "agent", n_agents)
    rnd = _get_int(obj, "round", 0, MAX_ROUNDS)
    final = obj.get("final")
    if final is not None and (type(final) is not int or not 0 <= final <= rnd):
        raise WireError(f"final: must be nil or a round in 0..{rnd}")
    bids = _get(obj, "bids", list)
    if len(bids) > 2:
        raise WireError("bids: at most two rounds' bids")
    out = []
    for b in bids:
        if not isinstance(b, dict):
            raise WireError("bids: each must be a map")
        if _index(b, "agent", n_agents) != agent:
            raise WireError("bids.agent: must be the sender's index")
        out.append(
            {"round": _get_int(b, "round", 1, rnd), "agent": agent, "bid": _bid(b.get("bid"), n_agents, n_tasks)}
        )
    path = _tasks(obj.get("path"), n_tasks, "path")
    return {"key": _get_str(obj, "key"), "agent": agent, "round": rnd, "final": final, "bids": out, "path": path}
