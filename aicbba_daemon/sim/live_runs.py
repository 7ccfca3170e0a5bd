"""Seeded live missions in process: random event streams on :class:`~.live.LiveSimulation`, each
outcome checked against the live rules (docs/live.md, "The in-process campaign").

A run draws, from its seed alone, a small scenario (one generator family, 3-6 agents, 4-12
tasks), a heuristic (H1..H4), a replan policy (``keep``, ``last:1``, ``full``) and a stream of
events, each one valid where it is drawn: a task added or cancelled, a robot's ``started``,
``done`` or ``failed`` on a task of its path, a ``report`` of its position and energy, a newcomer
joining, an agent leaving (its executing task released after the takeover delay).

The checker (:class:`LiveRules`) knows only what the run did (the events) and what each outcome
shows (the paths and states the agents hold), and after every event asks:

- converged, conflict-free, every path feasible from its robot's report, the recomputed score
  equal to the reported one (:func:`~.check.component_problems`);
- every executing task (started, not finished, failed or cancelled, its agent live) is in its
  agent's path;
- no cancelled task is in the mission or a path, no finished task in another agent's path or
  claimed by another, no failed task back in its robot's path, no path of an agent that left.

A report from where its robot can no longer reach its executing task fails that task (the
checker decides so from the report alone: :meth:`LiveRules.reported`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.catalog import HEURISTICS
from ..core.cbba import NONE
from ..core.generate import FAMILIES, generate
from ..core.model import Agent, Scenario, Task, relocated
from ..core.scoring import path_problems
from .check import component_problems
from .live import EventOutcome, LiveSimulation
from .simulator import SimConfig

POLICIES = ("keep", "last:1", "full")
#: Relative weights of the event kinds a stream draws from (an invalid draw is drawn again).
KINDS = {"add": 6, "cancel": 2, "started": 4, "done": 3, "failed": 1, "report": 2, "join": 1, "leave": 1}


@dataclass
class LiveRules:
    """What a run did, and the live rules checked against each outcome (see the module doc)."""

    executing: dict[str, str] = field(default_factory=dict)  # task -> the agent whose robot runs it
    done: dict[str, str] = field(default_factory=dict)  # task -> the agent that finished it
    failed: set[tuple[str, str]] = field(default_factory=set)  # (agent, task)
    cancelled: set[str] = field(default_factory=set)
    left: set[str] = field(default_factory=set)

    def did(self, kind: str, agent: str | None, task: str | None) -> None:
        """Record an event the run applied (the swarm accepted it)."""
        if kind == "leave" and agent is not None:
            self.left.add(agent)
            self.executing = {t: a for t, a in self.executing.items() if a != agent}
        if task is None:
            return
        if kind == "started" and agent is not None:
            self.executing[task] = agent
        elif kind in ("done", "failed", "cancel"):
            self.executing.pop(task, None)
            if kind == "done" and agent is not None:
                self.done[task] = agent
            elif kind == "failed" and agent is not None:
                self.failed.add((agent, task))
            elif kind == "cancel":
                self.cancelled.add(task)

    def reported(self, scn: Scenario, agent: str, position: tuple[float, ...], energy: float | None) -> None:
        """A report of ``agent``'s robot: an executing task it can no longer reach from there with
        what it has left (its finished tasks first, at the position: ``core.model.relocated``) is
        failed by the report (docs/live.md, "report")."""
        i = scn.agent_index[agent]
        left = float(scn.problem.energy[i]) if energy is None else energy
        passed = [scn.task_index[t] for t, a in self.done.items() if a == agent and t in scn.task_index]
        seen = relocated(scn.problem, i, position, left, passed=passed)
        for task in [t for t, a in self.executing.items() if a == agent]:
            if path_problems(seen, i, [*passed, scn.task_index[task]]):
                self.did("failed", agent, task)

    def problems(self, live: LiveSimulation, ev: EventOutcome) -> list[str]:
        """Why the outcome ``ev`` breaks a rule (empty when it holds them all)."""
        scn, out = ev.scenario, ev.outcome
        bad = [] if out.converged else ["did not converge"]
        bad += component_problems(scn.problem, out, live.reports)
        path_of = {aid: {scn.task_ids[j] for j in out.paths[i]} for i, aid in enumerate(scn.agent_ids)}
        for task, aid in self.executing.items():
            if task not in path_of[aid]:
                bad.append(f"executing {task} of {aid} moved (paths: {_holders(path_of, task)})")
        for task in self.cancelled:
            if task in scn.task_index or _holders(path_of, task):
                bad.append(f"cancelled {task} is back")
        for task, aid in self.done.items():
            j = scn.task_index.get(task)
            if j is None:
                bad.append(f"done {task} of {aid} is gone from the mission")
                continue
            others = [a for a in _holders(path_of, task) if a != aid]
            mine = scn.agent_index[aid]
            claims = {int(s.z[j]) for i, s in enumerate(out.states) if i not in out.departed} - {NONE, mine}
            if others or claims:
                bad.append(f"done {task} of {aid} is back (paths of {others}, claims of agents {sorted(claims)})")
        for aid, task in self.failed:
            if task in path_of.get(aid, ()):
                bad.append(f"failed {task} is back in the path of {aid}")
        for aid in self.left:
            if path_of.get(aid):
                bad.append(f"{aid} left but holds {sorted(path_of[aid])}")
        return bad


def _holders(path_of: dict[str, set[str]], task: str) -> list[str]:
    return [a for a, p in path_of.items() if task in p]


def run_stream(seed: int, events: int = 8) -> tuple[dict[str, Any], list[str]]:
    """One seeded run: what was drawn (and the events applied, with the owners after each), and
    the rules it broke (empty when it held them all)."""
    rng = np.random.default_rng([seed, 18])
    family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    n, m = int(rng.integers(3, 7)), int(rng.integers(4, 13))
    heuristic, policy = HEURISTICS[int(rng.integers(len(HEURISTICS)))], POLICIES[int(rng.integers(len(POLICIES)))]
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, heuristic, SimConfig(seed=seed), policy=policy)
    rules = LiveRules()
    drawn: dict[str, Any] = {"seed": seed, "family": family, "size": f"{n}x{m}", "heuristic": heuristic}
    drawn |= {"policy": policy, "events": [], "owners": [], "takeovers": []}
    bad = [f"before any event: {p}" for p in rules.problems(live, EventOutcome(scn, live.outcome, {}, {}))]
    kinds, weights = list(KINDS), np.array(list(KINDS.values()), dtype=float)
    for k in range(events):
        for _ in range(20):  # draw until an event is valid here
            kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
            event = _draw(kind, k, live, rules, rng)
            if event is not None:
                break
        else:
            continue
        running = [t for t, a in rules.executing.items() if kind == "leave" and a == event[1]]
        try:
            ev = event[0]()
        except ValueError as exc:  # drawn valid: a refusal is a broken rule too
            bad.append(f"event {k} ({kind}): refused: {exc}")
            continue
        rules.did(kind, event[1], event[2])
        if kind == "report":
            rules.reported(live.scn, event[1], *event[3])
        drawn["events"].append([kind, event[1], event[2]])
        drawn["owners"].append(ev.after)
        drawn["takeovers"] += [[t, ev.after.get(t)] for t in running]  # a left robot's executing task: its new owner
        what = " ".join(x for x in event[1:3] if x)
        bad += [f"event {k} ({kind} {what}): {p}" for p in rules.problems(live, ev)]
    return drawn, bad


def _draw(kind: str, k: int, live: LiveSimulation, rules: LiveRules, rng: np.random.Generator) -> tuple | None:
    """An event of ``kind`` valid on ``live`` now: (apply, agent, task[, a report's position and
    energy]), or None."""
    scn, out = live.scn, live.outcome
    up = [a for i, a in enumerate(scn.agent_ids) if live.sim.live[i]]

    def pick(xs: list[Any]) -> Any:
        return xs[int(rng.integers(len(xs)))] if xs else None

    if kind == "add":
        tid = f"n{k}"
        task = Task(tid, tuple(float(x) for x in rng.uniform(0, 100, 2)), float(rng.uniform(5, 60)))
        return (lambda: live.apply(add=[task])), None, tid
    if kind == "cancel":
        tid = pick([t for t in scn.task_ids if t not in rules.done])
        return None if tid is None else ((lambda: live.apply(cancel=[tid])), None, tid)
    if kind == "started":  # a robot that executes nothing starts the next task of its path
        busy = set(rules.executing.values())
        ahead = {a: [scn.task_ids[j] for j in out.paths[scn.agent_index[a]]] for a in up if a not in busy}
        ahead = {a: [t for t in ts if t not in rules.done] for a, ts in ahead.items()}
        got = pick([(a, ts[0]) for a, ts in ahead.items() if ts])
        return None if got is None else ((lambda: live.progress("started", *got)), *got)
    if kind in ("done", "failed"):
        got = pick(sorted((a, t) for t, a in rules.executing.items()))
        return None if got is None else ((lambda: live.progress(kind, *got)), *got)
    if kind == "report":
        aid = pick(up)
        if aid is None:
            return None
        i = scn.agent_index[aid]
        pos = tuple(float(x) for x in scn.problem.start[i] + rng.uniform(-10, 10, scn.problem.start.shape[1]))
        budget = float(scn.problem.energy[i])
        energy = budget * float(rng.uniform(0.5, 1.0)) if np.isfinite(budget) else None
        return (lambda: live.report(aid, pos, energy)), aid, None, (pos, energy)
    if kind == "join":
        base = scn.agents[0]
        start = tuple(float(x) for x in rng.uniform(0, 100, 2))
        newcomer = Agent(f"j{k}", start, None, base.energy, base.energy_per_distance)
        return (lambda: live.join(newcomer)), newcomer.id, None
    if kind == "leave" and len(up) > 2:
        aid = pick(up)
        return (lambda: live.leave(aid)), aid, None
    return None
