"""A newcomer's request to join a live mission (docs/live.md, "Agents join"): UTF-8 JSON on
``join/<agent>``, ``{"v": 1, "kind": "join", "agent": ID, "description": AGENT}`` where AGENT is
the robot's own description in the scenario's agent format (docs/formats.md) with the same id.

Decoding checks the size cap first, then JSON, kind, version, that the agent is the key's and
the description an object naming it; the description itself is validated by the scenario
loader when a receiver builds the mission that includes it (``daemon/joins.py``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from .plans import _json_message, _str
from .wirebase import SCHEMA_VERSION, WireError

#: A description is a few hundred bytes (capabilities included); a larger join is refused unread.
MAX_JOIN_BYTES = 4096


@dataclass(frozen=True)
class Join:
    """Agent ``agent`` asks to join, describing its robot (``description``, the agent format)."""

    agent: str
    description: dict[str, Any]


def encode_join(j: Join) -> bytes:
    """The wire form of a join request (compact UTF-8 JSON)."""
    obj = {"v": SCHEMA_VERSION, "kind": "join", "agent": j.agent, "description": j.description}
    data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    if len(data) > MAX_JOIN_BYTES:
        raise WireError(f"join: {len(data)} bytes, over the cap of {MAX_JOIN_BYTES}")
    return data


def decode_join(data: bytes, *, agent: str) -> Join:
    """Validate and decode a join put on agent ``agent``'s key (another agent's is refused)."""
    obj = _json_message(data, "join", MAX_JOIN_BYTES, "a join request")
    j = Join(agent=_str(obj, "agent"), description=obj.get("description"))  # type: ignore[arg-type]
    if j.agent != agent:
        raise WireError(f"agent: '{j.agent}' does not match the key's agent '{agent}'")
    if not isinstance(j.description, dict) or j.description.get("id") != agent:
        raise WireError(f"description: must be an agent object whose id is '{agent}'")
    return j
