"""An agent's state carried from a live mission into its child (docs/live.md, "Replan policies").

A child mission (tasks added or cancelled by ``aicbba task add`` / ``cancel``) has the same agents
as its parent; its tasks are the parent's that were not retired, in the parent's order, then the
new ones. Every agent carries its view by the same rule, so the views stay as consistent as they
were: each task that stays keeps its winning bid and winner, new tasks start unclaimed, retired
ones are gone, clock stamps are kept. What the agent keeps of its own bundle is the policy:

- ``keep``: every task it held that stays (only new or freed tasks are auctioned);
- ``last:N``: all but the last N of its bundle (after Buckman, Choi and How 2019, CBBA with
  partial replanning): those are released in its view and re-auctioned;
- ``full``: nothing; every view starts unclaimed and every task is auctioned again.

Under every policy, a departed robot's executing tasks that the others freed (``AgentState.freed``)
and are still open compete with kept tasks too (``bundle.greedy_cut``): a kept task yields to a
better one of them. A bundle that loses tasks keeps its path order: for metric travel costs a
sub-path of a feasible path is feasible. The carried state is rebuilt at the next step
(``needs_build``).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from ..core.cbba import NONE, AgentState
from ..core.model import MAX_REWARD
from .joins import remap_agents

if TYPE_CHECKING:
    from .session import AgentSession

T = TypeVar("T")


def child_tasks(
    parent: Sequence[T], retired: Collection[str], added: Sequence[T], key: Callable[[T], Any] = lambda t: t
) -> list[T]:
    """The child mission's tasks (ids, or task objects and ``key`` giving their id): the parent's
    not retired, in order, then the added ones. The one rule of a child's task order: the
    daemons' task events (``daemon/tasks.py``) and the simulator's (``sim/live.py``) use it."""
    gone = set(retired)
    return [t for t in parent if key(t) not in gone] + list(added)


def kept_bundle(bundle: Sequence[int], policy: str) -> tuple[int, ...]:
    """The part of a bundle (in the order it was built) that a replan ``policy`` keeps."""
    if policy == "full":
        return ()
    if policy.startswith("last:"):
        n = int(policy.split(":", 1)[1])
        return tuple(bundle[: max(0, len(bundle) - n)])
    return tuple(bundle)


def carry(
    state: AgentState,
    old_tasks: Sequence[str],
    new_tasks: Sequence[str],
    policy: str,
    locked: Collection[int] = (),
) -> AgentState:
    """Agent ``state.index``'s state in the parent mission (tasks ``old_tasks``), carried into the
    child (tasks ``new_tasks``, same agents) by ``policy`` (see the module doc). ``locked``: the
    parent's tasks this agent's robot executes (kept in its path whatever the policy). Claims
    above any bid (every agent's locks, ``progress.LOCK_BID``) are kept under every policy."""
    col = {t: j for j, t in enumerate(old_tasks)}
    new_of = {col[t]: jn for jn, t in enumerate(new_tasks) if t in col}
    y = np.zeros(len(new_tasks))
    z = np.full(len(new_tasks), NONE, dtype=np.int32)
    for jo, jn in new_of.items():
        if policy != "full" or state.y[jo] > MAX_REWARD:
            y[jn], z[jn] = state.y[jo], state.z[jo]
    staying = [(j, b) for j, b in zip(state.bundle, state.bids) if j in new_of]
    keep = set(kept_bundle([j for j, _ in staying], policy))
    mine = z == state.index
    for jo, jn in new_of.items():  # own claims the policy released (or lost with the bundle)
        if mine[jn] and jo not in keep and jo not in locked:
            y[jn], z[jn] = 0.0, NONE
    bundle = tuple(new_of[j] for j, _ in staying if j in keep)
    freed = None  # a departed robot's freed executing tasks still open: still rivals of kept ones
    if state.freed is not None:
        freed = np.zeros(len(new_tasks), dtype=bool)
        for jo, jn in new_of.items():
            freed[jn] = bool(state.freed[jo]) and z[jn] == NONE
        freed = freed if freed.any() else None
    return replace(
        state,
        y=y,
        z=z,
        s=state.s.copy(),
        bundle=bundle,
        bids=tuple(b for j, b in staying if j in keep),
        kept=len(bundle),
        guard=None if policy == "full" else z != NONE,
        path=tuple(new_of[j] for j in state.path if j in new_of and (j in keep or j in locked)),
        needs_build=True,
        freed=freed,
    )


def inherit(
    child: AgentSession,
    parent: AgentSession,
    tasks: tuple[Sequence[str], Sequence[str]],
    policy: str,
    agents: tuple[Sequence[str], Sequence[str]] | None = None,
) -> None:
    """``child`` (a session of the child mission) takes ``parent``'s state: renumbered by agent id
    when ``agents`` (parent's ids, child's ids) differ (a newcomer joined, ``joins.py``), then
    carried by task (``tasks``: the parent's ids, the child's) under the replan ``policy``; its
    released agents stay masked, what it observed of each agent's liveness goes on
    (``Membership.carry``), and its robot's locks, failures, finished tasks and last report go on."""
    old_tasks, new_tasks = tasks
    state, departed = parent.state, set(parent.departed)
    taking = dict(parent.taking)
    n = len(parent.members.heard)
    same = {k: k for k in range(n)}  # each agent's index in the parent -> in the child
    if agents is not None and list(agents[0]) != list(agents[1]):
        at = {a: i for i, a in enumerate(agents[1])}
        same = {k: at[a] for k, a in enumerate(agents[0]) if a in at}
        state = remap_agents(state, agents[0], agents[1])
        departed = {at[agents[0][k]] for k in departed if agents[0][k] in at}
        taking = {at[agents[0][k]]: t for k, t in taking.items() if agents[0][k] in at}
    col = {t: j for j, t in enumerate(new_tasks)}

    def moved(js: Collection[int]) -> set[int]:
        return {col[old_tasks[j]] for j in js if old_tasks[j] in col}

    child.state = carry(state, old_tasks, new_tasks, policy, locked=parent.locked | parent.done)
    child.departed, child.taking = departed, taking
    child.members.carry(parent.members, same)
    child.locked, child.excluded, child.done = moved(parent.locked), moved(parent.excluded), moved(parent.done)
    child.reported = parent.reported
