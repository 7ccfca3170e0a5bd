"""What an agent daemon tells its robot and any client: its plan, on change, and the mission it holds.

The daemon puts ``plan/<id>`` (``transport/plans.py``) when the mission changed, when the agent
comes to see its swarm agreed or no longer agreed, and, while agreed, when its tasks or digest
changed. While it converges the plan says ``agreed: false`` once (with the tasks it held then),
and nothing more goes on the air until it agreed again.
The revision is the wall-clock millisecond of the change, and always at least one more than the
previous revision: it rises with every change, across restarts of the daemon too (while its clock
does not step back by more than the restart took), so a reader orders plans by revision alone.
Two queryables answer late readers: ``plan/<id>`` with the latest plan, and ``held/<id>`` with
the mission this agent runs (its payload exactly as it arrived), so that a reader such as
``aicbba swarm status`` learns the task set from the swarm after the orchestrator exited.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.cbba import DONE_BID
from ..core.model import Scenario
from ..session.session import AgentSession
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.plans import Plan, PlannedTask, encode_plan


def agreed(session: AgentSession) -> bool:
    """Whether the agent sees its swarm agreed: a first step taken, and every live neighbour on its
    side heard with the agent's own digest (a fixed point of the rules: nothing changes until news
    comes). No quiet time is waited for; what kept a partition's sides from starting the same
    tasks is the hold (``session/hold.py``), not a wait."""
    return session.agrees()


def plan_of(
    agent: str,
    mission: str,
    scn: Scenario,
    session: AgentSession,
    revision: int,
    busy: bool = False,
    hold: bool = False,
) -> Plan:
    """Agent ``agent``'s plan now: its path's tasks in execution order (``busy``: the state awaits
    its improvement phase, so it is not agreed yet; ``hold``: robots start no new task)."""
    tasks = tuple(
        PlannedTask(
            scn.tasks[j].id,
            tuple(float(x) for x in scn.tasks[j].position),
            float(scn.tasks[j].reward),
            "executing" if j in session.locked else "planned",
        )
        for j in session.state.path
        if j not in session.done
    )
    done = [j for j in session.state.path if j in session.done]
    at, left = session.reported if session.reported is not None else (None, None)
    return Plan(
        at=at,
        energy=None if left is None or math.isinf(left) else left,
        agent=agent,
        mission=mission,
        revision=revision,
        agreed=agreed(session) and not busy,
        hold=hold,
        digest=session.own_digest(),
        tasks=tasks,
        done=tuple(scn.tasks[j].id for j in done),
        finished={
            scn.tasks[j].id: scn.agent_ids[int(session.state.z[j])]
            for j in np.flatnonzero(session.state.y >= DONE_BID)
            if session.state.z[j] >= 0
        },
        banked=float(sum(scn.tasks[j].reward for j in done)),
    )


class PlanBoard:
    """The plan and held mission of agent ``agent`` on ``transport`` (see the module doc)."""

    def __init__(self, transport: Transport, keys: SwarmKeys, agent: str, wall: Callable[[], float]) -> None:
        self.transport, self.keys, self.agent, self.wall = transport, keys, agent, wall
        self.revision = 0
        self.plan: Plan | None = None
        self.payload: bytes | None = None
        self.mission: bytes | None = None
        self._said: tuple | None = None
        self.sent = self.bytes = 0

    def declare(self) -> None:
        """Declare the plan's publisher and the two queryables."""
        self.transport.advertise(self.keys.plan(self.agent))
        self.transport.serve(self.keys.plan(self.agent), lambda: self.payload)
        self.transport.serve(self.keys.held(self.agent), lambda: self.mission)

    def hold(self, payload: bytes) -> None:
        """The mission this agent now runs (its payload as received)."""
        self.mission = payload

    def update(
        self, mission: str, scn: Scenario, session: AgentSession, now: float, heard: bool = True, busy: bool = False
    ) -> bool:
        """Publish the plan when what it says changed; whether it did. No plan of a mission goes
        out before the agent ``heard`` every live agent of it on it (a full bid of each delivered,
        ``MissionRun.unseen``): until then its claims are its own alone (a newcomer's or a
        restarted agent's first build holds tasks others finished or execute, which their bids
        tell it), and the plan it would say is only that. ``busy``: see :func:`plan_of`; ``now``:
        the session's clock (whether starts are on hold)."""
        if not heard and (self._said is None or self._said[0] != mission):
            return False
        ok, hold = agreed(session) and not busy, session.starts_on_hold(now)
        locked = (tuple(sorted(session.locked)), tuple(sorted(session.done)), session.reported, hold)  # news at once
        said = (mission, ok, tuple(session.state.path) if ok else None, session.own_digest() if ok else "", locked)
        if said == self._said:
            return False
        self._said = said
        self.revision = max(self.revision + 1, int(self.wall() * 1000))
        self.plan = plan_of(self.agent, mission, scn, session, self.revision, busy, hold)
        self.payload = encode_plan(self.plan)
        self.transport.put(self.keys.plan(self.agent), self.payload)
        self.sent += 1
        self.bytes += len(self.payload)
        return True
