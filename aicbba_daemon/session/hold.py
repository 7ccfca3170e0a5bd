"""When robots start no new task: while an agent of the mission may be cut off rather than gone
(docs/live.md, "Starts on hold").

An agent whose liveliness token is up but who was not heard within its heartbeat timeout is
*silent*: hung, or on the other side of a partition, where its robot goes on executing and
starting tasks. This side released its tasks (the executing ones after the takeover delay), and
both sides auction the tasks that arrive meanwhile. A robot here that started one of them would
meet the other side's robot at the heal, and the heal would move one robot's executing task.
So while some agent of the mission has been silent for less than the takeover delay, robots
start no new task (they finish what they execute) and the plans say ``hold``: the same bound a
lock holds whatever the network does. A split longer than that is the partition's price, as for
locks. An agent whose token is gone (a killed process) holds nothing; neither does a mission
without a takeover delay.
"""

from __future__ import annotations

import math

from .membership import Membership


def starts_held_until(members: Membership, me: int, takeover_s: float) -> float:
    """When the hold ends (``-inf``: no silent agent): the latest of each silent agent's silence
    deadline plus ``takeover_s``, among the agents other than ``me`` whose token is up."""
    if takeover_s <= 0:
        return -math.inf
    return max(
        (
            members.deadline(k) + takeover_s
            for k in range(members.n)
            if k != me and members.token[k] and k not in members.live
        ),
        default=-math.inf,
    )
