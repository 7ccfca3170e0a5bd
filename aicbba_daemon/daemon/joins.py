"""Agents that join a live mission they were not in (docs/live.md, "Agents join").

A daemon started with its robot's description (``aicbba agent --describe FILE`` or the robot
flags) that finds a mission without its id derives the mission with itself joined
(:func:`joined_mission`), runs it, and puts ``join/<id>`` with its description until every
agent of the mission with a liveliness token was heard on the new mission. Each agent that hears
the join derives the same mission from the one it runs (every field is computed from the
parent and the descriptions, the mission id too) and carries its state into it by agent and task
id (``session/carry.py``), so nobody holds the mission alone: not the orchestrator, not the
newcomer. ``held/<id>`` then serves the derived mission, so a later reader or a restarted
daemon gets it from any agent.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..core.validate import scenario_from_dict
from ..session.joins import join_agents
from ..transport.joins import Join, decode_join, encode_join
from ..transport.keys import SwarmKeys
from ..transport.wire import Mission

#: A join not yet heard by every agent of the mission is put again this often (s).
JOIN_REPUT_S = 1.0
#: Fault settings that hold one entry per agent: a derived mission has another agent count.
PER_AGENT_FAULTS = ("neighbors", "topology", "schedule", "clock_skew_ms")


def joined_mission(mission: Mission, description: dict[str, Any]) -> Mission:
    """``mission`` with the agent ``description`` (the scenario's agent format) joined: the base
    agents, then every joined agent sorted by id; the same on every agent that derives it.
    ValueError (naming ``description.<field>``) when the description is not a valid agent of
    this mission (a bad field, another dimension, an id already among the base agents)."""
    agents = list(mission.scenario.get("agents", []))
    doc = {**mission.scenario, "agents": [*agents, description]}
    try:
        scn = scenario_from_dict(doc)
    except ValueError as exc:
        raise ValueError(re.sub(r"^agents\[\d+\]", "description", str(exc))) from None
    canonical = scn.agents[-1].to_json()  # one form, whatever order or defaults the file had
    agents, joined = join_agents(agents, mission.joined, canonical)
    doc = {**mission.scenario, "agents": agents}
    scenario_from_dict(doc)  # the joined ones together still make a scenario
    base = mission.parent if mission.joined else mission.mission_id
    revision = mission.revision if mission.joined else mission.revision + 1
    said = json.dumps([base, agents[len(agents) - len(joined) :]], sort_keys=True, separators=(",", ":"))
    tag = hashlib.sha256(said.encode()).hexdigest()[:12]
    return replace(
        mission,
        mission_id=f"{base[:40]}+{tag}",
        scenario=doc,
        parent=base,
        revision=revision,
        replan="keep",
        joined=joined,
        fault={k: v for k, v in mission.fault.items() if k not in PER_AGENT_FAULTS},
    )


class Joiner:
    """This daemon's side of joining: its own description (None: it never joins), the join it
    puts, and the joins of others it applies."""

    def __init__(self, agent: str, keys: SwarmKeys, description: dict[str, Any] | None) -> None:
        self.agent, self.keys = agent, keys
        self.payload = None if description is None else encode_join(Join(agent, {**description, "id": agent}))
        self.description = None if self.payload is None else decode_join(self.payload, agent=agent).description
        self.next_put = 0.0
        self.puts = 0

    def own(self, mission: Mission) -> Mission | None:
        """The mission with this agent joined, when it is not an agent of ``mission`` and has a
        description; ValueError when its description does not fit the mission."""
        if self.description is None:
            return None
        return joined_mission(mission, self.description)

    def heard(self, mission: Mission, key: str, payload: bytes) -> Mission | None:
        """A join on ``key``: the mission with that agent joined (None when it is already an
        agent of ``mission``); WireError or ValueError when the join is bad."""
        j = decode_join(payload, agent=SwarmKeys.last_chunk(key))
        if any(a.get("id") == j.agent for a in mission.scenario.get("agents", [])):
            return None
        return joined_mission(mission, j.description)

    def due(self, now: float, unheard: bool, put: Callable[[str, bytes], None]) -> None:
        """Put the join (every :data:`JOIN_REPUT_S`) while some agent of the mission is ``unheard``
        on it, for a joiner."""
        if self.payload is None or not unheard or now < self.next_put:
            return
        put(self.keys.join(self.agent), self.payload)
        self.next_put, self.puts = now + JOIN_REPUT_S, self.puts + 1
