"""A robot's progress in its agent's session: a started task is locked, a failed one freed
(docs/live.md, "Robots execute").

- **started**: the task must be in the agent's path. It becomes the first task of the path, leaves
  the auctioned bundle for the engine's ``base_path`` (the agent keeps doing it whatever the
  auction says), and the agent's claim on it becomes :data:`LOCK_BID`, above any bid an agent can
  make (rewards are at most ``MAX_REWARD``): consensus spreads the claim, nobody outbids it, and
  the decision table needs no new rule. When the path no longer fits the budget with it first,
  tasks are released from the end until it does.
- **done** (the task must be executing): it stays the agent's for the mission's life with a claim
  of ``DONE_BID`` that nothing releases (not a departure either), at the head of its path, and
  moves from the plan's tasks to its ``done`` list (reward banked).
- **failed**: the task leaves the path and the lock; the agent's claim is reset (its next bid
  says so, and the decision table resets it everywhere: the task is auctioned again) and the
  agent never bids on it again in this mission (the engine's ``allowed`` mask).

- **report** (the robot's position and the energy it has left): the agent's engine plans from
  there (``core.model.relocated``: the agent starts at the position with that energy, and its done
  tasks lie at it, so they cost nothing more). Its done tasks go first in the path, then its
  executing ones, then the auctioned ones, and the path is cut at the first task that no longer
  fits (prefix costs only grow, by the triangle inequality): an auctioned task after the cut is
  released, an executing one is failed (the robot cannot reach it with what it has left), a done
  one stays. The bids it keeps stand as they are; the next step may add tasks to the shorter
  path (``needs_build``).

A lock ends when its agent is gone past the takeover delay: the others release a departed agent's
other claims at once and its locks ``Timing.takeover_s`` later (the daemons: one heartbeat
timeout; :meth:`~.session.AgentSession.take_over`). A live mission's child keeps the locks
(``carry``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ..core.cbba import DONE_BID, LOCK_BID, NONE, CbbaEngine
from ..core.model import MAX_COORDINATE, relocated
from ..core.scoring import path_problems

if TYPE_CHECKING:
    from .session import AgentSession

__all__ = [
    "DONE_BID",
    "LOCK_BID",
    "done_task",
    "fail_task",
    "lose_locks",
    "rebuild_engine",
    "report_position",
    "start_task",
]


def rebuild_engine(session: AgentSession) -> None:
    """The session's engine with its locked tasks as ``base_path`` and its failed ones masked."""
    old, problem = session.engine, session.problem
    allowed = None
    if session.excluded:
        allowed = np.ones(problem.n_tasks, dtype=bool)
        allowed[sorted(session.excluded)] = False
    if session.reported is not None:
        problem = relocated(problem, old.index, *session.reported, passed=session.done)
    base = [j for j in session.state.path if j in session.locked or j in session.done]
    session.engine = CbbaEngine(problem, old.index, old.heuristic, base_path=base, allowed=allowed, base_first=True)


def start_task(session: AgentSession, j: int, now: float, stamp_s: float = 0.0) -> str | None:
    """The agent's robot started task ``j``: lock it (see the module doc); None, or why not.

    ``stamp_s`` (wall-clock seconds) is added to the lock's claim, so of two robots that execute
    one task (a returning zombie's and the one that took over after the takeover delay) the later
    lock wins everywhere, and the zombie's agent loses the task."""
    st = session.state
    if j in session.locked:
        return None
    if j not in st.path or j in session.done:
        return "not in the agent's plan"
    if session.starts_on_hold(now):
        return "starts are on hold (an agent of the mission is silent)"
    i = session.index
    y, z = st.y.copy(), st.z.copy()
    y[j], z[j] = LOCK_BID + max(0.0, float(stamp_s)), i
    held = session.locked | session.done
    ahead = [t for t in st.path if t in held]
    path = [*ahead, j, *(t for t in st.path if t != j and t not in held)]
    problem = session.engine.problem
    while path_problems(problem, i, path) and len(path) > len(ahead) + 1:
        path.pop()  # release from the end until the path fits again
    keep = set(path)
    for t in st.path:
        if t not in keep:
            y[t], z[t] = 0.0, NONE
    pairs = [(t, b) for t, b in zip(st.bundle, st.bids) if t != j and t in keep]
    session.state = replace(
        st,
        y=y,
        z=z,
        path=tuple(path),
        bundle=tuple(t for t, _ in pairs),
        bids=tuple(b for _, b in pairs),
        needs_build=True,
    )
    session.locked.add(j)
    rebuild_engine(session)
    session.dirty, session.last_change, session.next_bid = True, now, now
    return None


def fail_task(session: AgentSession, j: int, now: float) -> str | None:
    """The agent's robot failed task ``j``: free it for the others, never again for this agent."""
    st = session.state
    if j in session.done or (j not in session.locked and j not in st.path):
        return "not in the agent's plan"
    y, z = st.y.copy(), st.z.copy()
    y[j], z[j] = 0.0, NONE
    pairs = [(t, b) for t, b in zip(st.bundle, st.bids) if t != j]
    session.state = replace(
        st,
        y=y,
        z=z,
        path=tuple(t for t in st.path if t != j),
        bundle=tuple(t for t, _ in pairs),
        bids=tuple(b for _, b in pairs),
        needs_build=True,
    )
    session.locked.discard(j)
    session.excluded.add(j)
    rebuild_engine(session)
    session.dirty, session.last_change, session.next_bid = True, now, now
    return None


def learn_done(session: AgentSession, tasks: Sequence[int]) -> None:
    """The swarm says this agent finished ``tasks`` (a claim of :data:`DONE_BID` naming it, from
    an earlier life of it: it was restarted): they are its done tasks, at the head of its path
    (the route passed them), never bid on again; it rebuilds at once."""
    new = [j for j in dict.fromkeys(tasks) if j not in session.done]
    st = session.state
    kept = [t for t in st.path if t in session.done]  # finished before, already at the head
    session.done.update(new)
    session.locked.difference_update(new)
    rest = [t for t in st.path if t not in session.done]
    pairs = [(t, b) for t, b in zip(st.bundle, st.bids) if t not in session.done]
    session.state = replace(
        st,
        path=(*kept, *new, *rest),
        bundle=tuple(t for t, _ in pairs),
        bids=tuple(b for _, b in pairs),
        needs_build=True,
    )
    rebuild_engine(session)
    session.dirty = True


def lose_locks(session: AgentSession) -> None:
    """Locked tasks whose winner is now another agent (a later lock of another robot: this agent
    was a zombie whose tasks were taken over) leave the lock and the path; it rebuilds at once."""
    st, i = session.state, session.index
    lost = {j for j in session.locked if st.z[j] != i}
    session.locked -= lost
    session.state = replace(st, path=tuple(t for t in st.path if t not in lost), needs_build=True)
    rebuild_engine(session)
    session.dirty = True


def done_task(session: AgentSession, j: int, now: float, stamp_s: float = 0.0) -> str | None:
    """The agent's robot finished task ``j`` (it must be executing): the task stays the agent's
    for the mission's life with a claim of :data:`DONE_BID` (never outbid, never released, not
    even when the agent departs), stays at the head of its path (the route passed it: what is left
    of the budget counts from there), and leaves the plan's tasks for its ``done`` list; its
    reward is banked."""
    if j in session.done:
        return None
    if j not in session.locked:
        return "not executing (started) by the agent's robot"
    st = session.state
    y = st.y.copy()
    y[j] = DONE_BID + max(0.0, float(stamp_s))
    session.state = replace(st, y=y, needs_build=True)
    session.locked.discard(j)
    session.done.add(j)
    rebuild_engine(session)
    session.dirty, session.last_change, session.next_bid = True, now, now
    return None


def report_position(session: AgentSession, position: Sequence[float], energy: float | None, now: float) -> str | None:
    """The agent's robot is at ``position`` with ``energy`` left (None: the agent's budget in the
    mission): plan from there and cut the path where it no longer fits (see the module doc);
    None, or why the report is refused."""
    problem, i = session.problem, session.index
    pos = tuple(float(x) for x in position)
    if len(pos) != problem.start.shape[1]:
        return f"position: {len(pos)} coordinates, the mission is {problem.start.shape[1]}-D"
    if not all(math.isfinite(x) and abs(x) <= MAX_COORDINATE for x in pos):
        return f"position: coordinates must be finite, at most {MAX_COORDINATE:g} in size"
    left = float(problem.energy[i]) if energy is None else float(energy)
    if not left >= 0.0:  # NaN too
        return "energy: must be a number >= 0"
    session.reported = (pos, left)
    st, held = session.state, session.locked | session.done
    order = [
        *(j for j in st.path if j in session.done),
        *(j for j in st.path if j in session.locked),
        *(j for j in st.path if j not in held),
    ]
    session.state = replace(st, path=tuple(order))
    rebuild_engine(session)
    seen = session.engine.problem
    fits = next((k for k in range(len(order), 0, -1) if not path_problems(seen, i, order[:k])), 0)
    fits = max(fits, sum(1 for j in order if j in session.done))  # what is done stays done
    cut = order[fits:]
    if cut:
        y, z = st.y.copy(), st.z.copy()
        y[cut], z[cut] = 0.0, NONE
        pairs = [(t, b) for t, b in zip(st.bundle, st.bids) if t not in cut]
        session.state = replace(
            st,
            y=y,
            z=z,
            path=tuple(order[:fits]),
            bundle=tuple(t for t, _ in pairs),
            bids=tuple(b for _, b in pairs),
            needs_build=True,
        )
        failed = session.locked.intersection(cut)
        session.locked -= failed
        session.excluded |= failed
        rebuild_engine(session)
    else:
        session.state = replace(session.state, needs_build=True)
    session.dirty, session.last_change, session.next_bid = True, now, now
    return None
