"""Live missions in process: task events on a converged swarm, the daemons' own rules (docs/live.md).

A :class:`LiveSimulation` runs a mission to convergence in synchronous rounds
(:class:`~.simulator.Simulation`), then applies task events one at a time: each event gives the
child scenario (:func:`child_scenario`, the same rule as ``daemon/tasks.py``: the parent's tasks
not retired, in order, then the added ones), and every agent's session carries its state into the
child by the replan policy (``AgentSession.inherit``, the code the daemons run), then the child
runs to convergence. Clock stamps go on from the parent's (a child's first stamps are newer than
anything said before). Deterministic by seed. Reported per event (:class:`EventOutcome`): the
child's outcome, the owners of every task before and after, and the churn (tasks that stayed and
lost or changed their owner).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from ..core.model import Agent, Scenario, Task
from ..core.validate import scenario_from_dict
from ..session.carry import child_tasks
from ..session.joins import join_agents
from ..session.progress import done_task, fail_task, report_position, start_task
from ..session.session import AgentSession
from .simulator import SimConfig, SimOutcome, Simulation


def child_scenario(scn: Scenario, add: Sequence[Task] = (), cancel: Sequence[str] = ()) -> Scenario:
    """``scn`` with the tasks ``cancel`` retired and the tasks ``add`` appended (ids must be new)."""
    gone = set(cancel)
    unknown = gone - set(scn.task_ids)
    if unknown:
        raise ValueError(f"cancel: unknown tasks {sorted(unknown)}")
    clash = {t.id for t in add} & (set(scn.task_ids) - gone)
    if clash or len({t.id for t in add}) != len(add):
        raise ValueError(f"add: task ids already in the mission or given twice: {sorted(clash)}")
    return replace(scn, tasks=tuple(child_tasks(scn.tasks, gone, add, key=lambda t: t.id)), _index={})


def owners(scn: Scenario, out: SimOutcome) -> dict[str, str | None]:
    """Each task's owner (agent id; None: open) in an outcome's reported paths."""
    own: dict[str, str | None] = dict.fromkeys(scn.task_ids)
    for i, path in enumerate(out.paths):
        for j in path:
            own[scn.task_ids[j]] = scn.agent_ids[i]
    return own


@dataclass
class EventOutcome:
    """One event on a live simulation: the child's outcome and scenario, owners before and after,
    and ``churn``: tasks present before and after that had an owner before and another one (or
    none) after (an open task that found an owner is not churn)."""

    scenario: Scenario
    outcome: SimOutcome
    before: dict[str, str | None]
    after: dict[str, str | None]
    churn: list[str] = field(default_factory=list)


class LiveSimulation:
    """Mission ``scn`` run to convergence, then task events (:meth:`apply`) with replan ``policy``."""

    def __init__(self, scn: Scenario, heuristic: str, config: SimConfig = SimConfig(), policy: str = "keep") -> None:
        self.heuristic, self.config, self.policy = heuristic, config, policy
        self.scn = scn
        self.sim = Simulation(scn.problem, heuristic, config)
        self.outcome = self.sim.run()
        self.retired: set[str] = set()
        self.events: list[EventOutcome] = []
        self.reports: dict[int, tuple[tuple[float, ...], float]] = {}  # robots' last reports
        self.joined: tuple[str, ...] = ()  # agents that joined: the scenario's last ones

    def progress(self, event: str, agent: str, task: str) -> EventOutcome:
        """A robot's ``started``, ``done`` or ``failed`` on ``task`` (``session/progress.py``, the daemons' own
        rule), then rounds to convergence; ValueError when the agent's session refuses it."""
        j = self.scn.task_index[task]
        apply = {"started": start_task, "done": done_task, "failed": fail_task}[event]
        # a lock stamped with the round
        return self._progress(agent, lambda s: apply(s, j, self.sim.tally.rounds), f"{event} {task}", task)

    def _progress(
        self, agent: str, apply: Callable[[AgentSession], str | None], what: str, task: str | None = None
    ) -> EventOutcome:
        i = self.scn.agent_index[agent]
        if not self.sim.live[i]:
            raise ValueError(f"{what}: agent '{agent}' has left")
        before = owners(self.scn, self.outcome)
        why = apply(self.sim.sessions[i])
        if why is not None:
            raise ValueError(f"{what}: {why}")
        reported = self.sim.sessions[i].reported
        if reported is not None:
            self.reports[i] = reported
        self.sim.resume()
        out = self.outcome = self.sim.run()
        after = owners(self.scn, out)
        churn = sorted(t for t in after if t != task and before[t] is not None and before[t] != after[t])
        result = EventOutcome(self.scn, out, before, after, churn)
        self.events.append(result)
        return result

    def report(self, agent: str, position: Sequence[float], energy: float | None = None) -> EventOutcome:
        """A robot's ``report`` of its position and the energy it has left (``session/progress.py``),
        then rounds to convergence; ValueError when the agent's session refuses it. Kept in
        :attr:`reports` (agent index -> position, energy) for judging the outcome from there."""
        return self._progress(agent, lambda s: report_position(s, position, energy, self.sim.tally.rounds), "report")

    def join(self, agent: Agent) -> EventOutcome:
        """A newcomer joins (docs/live.md, "Agents join"): the child scenario with ``agent`` among
        the joined agents (``session/joins.py``, the daemons' own rule), every session carried into
        it by agent and task id, the newcomer's fresh, then rounds to convergence."""
        agents, joined = join_agents([a.to_json() for a in self.scn.agents], self.joined, agent.to_json())
        child = scenario_from_dict({**self.scn.to_json(), "agents": agents})
        return self._child(child, (), (), joined, "keep")  # a join auctions only what the newcomer bids for

    def leave(self, agent: str) -> EventOutcome:
        """Agent ``agent`` leaves (its daemon stopped or was killed): every other agent releases it
        as the daemons do (``AgentSession.release``): its unlocked tasks at once, and, once the
        swarm converged without them, its executing ones (``AgentSession.take_over``, the takeover
        delay); then rounds to convergence. It stays gone for the mission's life here."""
        k = self.scn.agent_index[agent]
        if not self.sim.live[k]:
            raise ValueError(f"leave: agent '{agent}' has left")
        if sum(self.sim.live) < 2:
            raise ValueError("leave: the last agent cannot leave")
        before = owners(self.scn, self.outcome)
        self.sim.live[k] = False
        self.sim.refresh()
        up = [s for i, s in enumerate(self.sim.sessions) if self.sim.live[i]]
        for s in up:
            s.timing = replace(s.timing, takeover_s=1.0)
            s.release(k, float(self.sim.tally.rounds))
        self.sim.resume()
        self.sim.run()
        for s in up:
            s.take_over(math.inf)
        self.sim.resume()
        out = self.outcome = self.sim.run()
        after = owners(self.scn, out)
        churn = sorted(t for t in after if before[t] is not None and before[t] != agent and before[t] != after[t])
        result = EventOutcome(self.scn, out, before, after, churn)
        self.events.append(result)
        return result

    def apply(self, add: Sequence[Task] = (), cancel: Sequence[str] = ()) -> EventOutcome:
        """One event: add and cancel tasks, carry every session into the child, run it to convergence."""
        if {t.id for t in add} & self.retired:
            raise ValueError("add: a retired task id is never used again")
        finished = sorted({self.scn.task_ids[j] for s in self.sim.sessions for j in s.done} & set(cancel))
        if finished:
            raise ValueError(f"cancel: task '{finished[0]}' is done (its reward is banked): it cannot be cancelled")
        return self._child(child_scenario(self.scn, add, cancel), add, cancel, self.joined, self.policy)

    def _child(
        self, child: Scenario, add: Sequence[Task], cancel: Sequence[str], joined: tuple[str, ...], policy: str
    ) -> EventOutcome:
        sim = Simulation(child.problem, self.heuristic, self.config)
        old_at = self.scn.agent_index
        for k, aid in enumerate(child.agent_ids):  # who left stays gone
            sim.live[k] = aid not in old_at or self.sim.live[old_at[aid]]
        sim.refresh()
        for k, aid in enumerate(child.agent_ids):  # stamps go on; a newcomer's from the latest round
            sim.clock[k] = self.sim.tally.rounds + (self.sim.clock[old_at[aid]] if aid in old_at else 0)
            if aid in old_at:
                old = self.sim.sessions[old_at[aid]]
                tasks, agents = (self.scn.task_ids, child.task_ids), (self.scn.agent_ids, child.agent_ids)
                sim.sessions[k].inherit(old, tasks, policy, agents)
        self.reports = {child.agent_index[self.scn.agent_ids[i]]: r for i, r in self.reports.items()}
        self.joined = joined
        before = owners(self.scn, self.outcome)
        out = sim.run()
        after = owners(child, out)
        event = {t.id for t in add} | set(cancel)
        churn = sorted(
            t for t in after if t in before and t not in event and before[t] is not None and before[t] != after[t]
        )
        self.scn, self.sim, self.outcome = child, sim, out
        self.retired |= set(cancel)
        result = EventOutcome(child, out, before, after, churn)
        self.events.append(result)
        return result
