"""Agents that join a live mission they were not in (docs/live.md, "Agents join").

A newcomer brings its robot's description (the scenario's agent format). Every agent that hears
it derives the same mission from the one it runs: the base mission's agents in their order, then
every agent joined since, sorted by id (:func:`join_agents`), so agents that hear two
newcomers in either order derive one mission. Agents carry their state into it by agent id
(:func:`remap_agents`: winners and clock stamps move with their agents; a newcomer starts with
no stamp) and then by task as for any child mission (``carry.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..core.cbba import NONE, AgentState

__all__ = ["join_agents", "remap_agents"]


def join_agents(
    agents: Sequence[dict[str, Any]], joined: Sequence[str], description: dict[str, Any]
) -> tuple[list[dict[str, Any]], tuple[str, ...]]:
    """The agents of a mission whose last ``len(joined)`` agents joined it (ids ``joined``), with
    ``description`` joined too (replacing an earlier description of the same id): the base
    agents, then the joined ones sorted by id; and the new ``joined`` ids."""
    base = list(agents[: len(agents) - len(joined)])
    if any(a.get("id") == description.get("id") for a in base):
        raise ValueError(f"description.id: '{description.get('id')}' is already an agent of the mission")
    later = {a["id"]: a for a in agents[len(base) :]}
    later[description["id"]] = description
    ids = tuple(sorted(later))
    return base + [later[i] for i in ids], ids


def remap_agents(state: AgentState, old: Sequence[str], new: Sequence[str]) -> AgentState:
    """Agent ``state``'s view with the agents ``old`` renumbered as in ``new`` (by id): winners
    and clock stamps follow their agents, an agent that is not in ``new`` loses its claims (its
    finished tasks too: it is not of this mission), a new agent starts with no stamp."""
    at = {a: i for i, a in enumerate(new)}
    move = np.array([at.get(a, NONE) for a in old], dtype=np.int32)
    z = np.where(state.z >= 0, move[np.maximum(state.z, 0)], NONE).astype(np.int32)
    y = np.where(z >= 0, state.y, 0.0)
    s = np.zeros(len(new), dtype=np.int64)
    keep = move >= 0
    s[move[keep]] = state.s[: len(old)][keep]
    return replace(state, index=at[old[state.index]], y=y, z=z, s=s, needs_build=True)
