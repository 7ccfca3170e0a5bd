"""Where a daemon that holds no mission finds one (docs/live.md): the ``mission`` queryable (an
orchestrator or a task event that runs now), else the mission a live agent runs, from the
``held/<id>`` queryables of up to :data:`MAX_ASKED` live agents.

A daemon asks when it starts, and again until it has read a mission (:class:`AskSchedule`: after
:data:`FIRST_GAP_S`, the gap doubling up to :data:`ASK_AGAIN_S`). A liveliness query made just
after a client session opened sometimes comes back empty within a millisecond, although the router
holds the swarm's tokens (three runs of tests/daemon/test_task_events.py at once on 2 cores, twice:
at least 7 of 34 daemons found no token at their start). Without asking again such a daemon idled
until the next task event, as nothing else puts a live mission once its orchestrator exited. The
agents to ask are those the query names and those the daemon's own token watch has seen
(``known``). Each ask blocks the caller at most ``MISSION_S + TOKENS_S + MAX_ASKED x HELD_S`` (6 s;
an agent that holds no mission answers at once), and only while there is no mission to run.
"""

from __future__ import annotations

from collections.abc import Iterable

from ..transport.keys import SwarmKeys
from ..transport.memory import Transport

__all__ = ["ASK_AGAIN_S", "FIRST_GAP_S", "MAX_ASKED", "AskSchedule", "find_mission"]

#: Seconds from the first ask to the second; the gap doubles at each ask, up to :data:`ASK_AGAIN_S`.
FIRST_GAP_S = 0.25
#: The longest gap between two asks of a daemon that has read no mission yet (seconds).
ASK_AGAIN_S = 2.0
#: How many live agents are asked for the mission they hold, at most, per ask.
MAX_ASKED = 3
MISSION_S, TOKENS_S, HELD_S = 2.0, 1.0, 1.0  # the queries' timeouts


class AskSchedule:
    """When a daemon that has read no mission asks again (:attr:`at`, on its own clock)."""

    def __init__(self) -> None:
        self.at, self.gap = float("inf"), FIRST_GAP_S

    def asked(self, now: float) -> None:
        """An ask was made at ``now``: the next is due one gap later, and the gap doubles."""
        self.at, self.gap = now + self.gap, min(2.0 * self.gap, ASK_AGAIN_S)


def find_mission(transport: Transport, keys: SwarmKeys, me: str, known: Iterable[str] = ()) -> list[bytes]:
    """The mission payloads the swarm answers with now (empty: nobody answered); ``known``: agent
    ids whose tokens the caller has seen, asked as well as those the liveliness query names."""
    missions = transport.fetch(keys.mission, MISSION_S)
    if missions:
        return missions
    named = {SwarmKeys.last_chunk(a) for a in transport.live_tokens(keys.alive(), TOKENS_S)}
    peers = sorted((named | set(known)) - {me})
    for aid in peers[:MAX_ASKED]:
        missions = transport.fetch(keys.held(aid), HELD_S)
        if missions:
            return missions
    return []
