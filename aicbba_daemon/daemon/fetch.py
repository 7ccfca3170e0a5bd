"""Where a daemon that holds no mission finds one (docs/live.md): the ``mission`` queryable (an
orchestrator or a task event that runs now), else the mission a live agent runs, from the
``held/<id>`` queryables of up to :data:`MAX_ASKED` live agents.

A daemon asks when it starts, and again every :data:`ASK_AGAIN_S` until it has read a mission: a
daemon that found no answer at its start (its swarm out of reach for a moment, a reply later than
the query's timeout on a starved machine) would otherwise idle until the next task event, as
nothing else puts a live mission once its orchestrator exited. Each ask blocks the caller for at
most ``MISSION_S + TOKENS_S + MAX_ASKED x HELD_S`` (6 s), and only while there is no mission to run.
"""

from __future__ import annotations

from ..transport.keys import SwarmKeys
from ..transport.memory import Transport

__all__ = ["ASK_AGAIN_S", "MAX_ASKED", "find_mission"]

#: Seconds between two asks of a daemon that has read no mission yet.
ASK_AGAIN_S = 2.0
#: How many live agents are asked for the mission they hold, at most, per ask.
MAX_ASKED = 3
MISSION_S, TOKENS_S, HELD_S = 2.0, 1.0, 1.0  # the queries' timeouts


def find_mission(transport: Transport, keys: SwarmKeys, me: str) -> list[bytes]:
    """The mission payloads the swarm answers with now (empty: nobody answered)."""
    missions = transport.fetch(keys.mission, MISSION_S)
    if missions:
        return missions
    peers = sorted({SwarmKeys.last_chunk(a) for a in transport.live_tokens(keys.alive(), TOKENS_S)} - {me})
    for aid in peers[:MAX_ASKED]:
        missions = transport.fetch(keys.held(aid), HELD_S)
        if missions:
            return missions
    return []
