"""Robots that drive their plans while tasks arrive, in simulated time (docs/live.md, "Live
experiments").

:func:`drive` takes a converged :class:`~.live.LiveSimulation` and runs its robots: each idle
robot starts the first task of its agent's plan that is not done (``started``: the lock), drives
to it in a straight line at ``speed`` units per second of simulated time, says ``done`` on
arrival and reports where it is and the energy it has left (``report``), then takes the next.
Task events arrive at their times (``LiveSimulation.apply``). Consensus is taken as instantaneous
against driving: every robot event and task event runs the session rounds to convergence at once
(their rounds and messages are counted). Measured: the reward banked over time, each task's wait
(its arrival to its completion), the tasks never done, churn per task event, rounds and
messages, and whether every outcome converged conflict-free and feasible, judged from the
robots' reports (``check.component_problems``). Deterministic by the simulation's seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.model import Task
from .check import component_problems
from .live import EventOutcome, LiveSimulation


@dataclass
class _Robot:
    pos: np.ndarray
    energy: float
    epd: float
    target: str | None = None
    origin: np.ndarray | None = None
    left_at: float = 0.0


@dataclass
class DriveOutcome:
    """What :func:`drive` measured (see the module doc)."""

    banked: list[tuple[float, float]] = field(default_factory=list)  # (t, reward banked so far)
    waits: dict[str, float] = field(default_factory=dict)  # task -> completion - arrival (s)
    undone: list[str] = field(default_factory=list)  # tasks present at the end, never done
    churn: list[int] = field(default_factory=list)  # per task event
    rounds: int = 0
    messages: int = 0
    bytes: int = 0
    steps: int = 0  # robot and task events run to convergence
    ok: bool = True
    problems: list[str] = field(default_factory=list)
    t_end: float = 0.0


class _Drive:
    """One drive of ``live``'s robots (see :func:`drive`)."""

    def __init__(self, live: LiveSimulation, speed: float) -> None:
        self.live, self.speed, self.out, self.t = live, speed, DriveOutcome(), 0.0
        self.robots = {
            a.id: _Robot(np.array(a.start, dtype=float), float(a.energy), float(a.energy_per_distance))
            for a in live.scn.agents
        }
        self.arrived = dict.fromkeys(live.scn.task_ids, 0.0)
        self.banked = 0.0
        self.out.banked.append((0.0, 0.0))

    def count(self, ev: EventOutcome) -> None:
        o, out = ev.outcome, self.out
        out.rounds += o.rounds
        out.messages += o.messages_sent
        out.bytes += o.bytes_sent
        out.steps += 1
        bad = ([] if o.converged else ["did not converge"]) + component_problems(
            ev.scenario.problem, o, self.live.reports
        )
        if bad:
            out.ok = False
            out.problems += [f"t={self.t:.3f}: {b}" for b in bad[:3]]

    def position(self, task: str) -> np.ndarray:
        scn = self.live.scn
        return np.array(scn.tasks[scn.task_index[task]].position, dtype=float)

    def start_idle(self) -> None:
        live = self.live
        for aid, r in self.robots.items():
            if r.target is not None:
                continue
            s = live.sim.sessions[live.scn.agent_index[aid]]
            first = next((j for j in s.state.path if j not in s.done), None)
            if first is None:
                continue
            if first not in s.locked:
                self.count(live.progress("started", aid, live.scn.task_ids[first]))
                if first not in s.locked:  # a report cut it meanwhile: try again later
                    continue
            r.target, r.origin, r.left_at = live.scn.task_ids[first], r.pos.copy(), self.t

    def eta(self, r: _Robot) -> float:
        assert r.target is not None and r.origin is not None
        return r.left_at + float(np.linalg.norm(self.position(r.target) - r.origin)) / self.speed

    def advance(self, to: float) -> None:
        for r in self.robots.values():
            if r.target is None or r.origin is None:
                continue
            goal = self.position(r.target)
            span = float(np.linalg.norm(goal - r.origin))
            frac = 1.0 if span == 0 else min(1.0, (to - r.left_at) * self.speed / span)
            new = r.origin + (goal - r.origin) * frac
            r.energy -= float(np.linalg.norm(new - r.pos)) * r.epd
            r.pos = new
        self.t = to

    def report(self, aid: str, r: _Robot) -> None:
        left = max(0.0, r.energy) if math.isfinite(r.energy) else None
        self.count(self.live.report(aid, tuple(float(x) for x in r.pos), left))

    def arrive(self, aid: str) -> None:
        r = self.robots[aid]
        task, r.target = r.target, None
        assert task is not None
        r.pos = self.position(task)
        scn = self.live.scn
        self.count(self.live.progress("done", aid, task))
        self.banked += float(scn.tasks[scn.task_index[task]].reward)
        self.out.waits[task] = self.t - self.arrived[task]
        self.out.banked.append((self.t, self.banked))
        self.report(aid, r)

    def event(self, add: Sequence[Task], cancel: Sequence[str]) -> None:
        cancel = [t for t in cancel if t not in self.out.waits]  # a done task cannot be cancelled
        ev = self.live.apply(list(add), cancel)
        self.count(ev)
        self.out.churn.append(len(ev.churn))
        for task in add:
            self.arrived[task.id] = self.t
        for aid, r in self.robots.items():  # a robot whose task was cancelled stops where it is
            if r.target is not None and r.target not in self.live.scn.task_index:
                r.target = None
                self.report(aid, r)


def drive(
    live: LiveSimulation,
    speed: float,
    arrivals: Sequence[tuple[float, Sequence[Task], Sequence[str]]] = (),
    horizon: float = math.inf,
) -> DriveOutcome:
    """Drive every robot of ``live`` at ``speed`` while the task events ``arrivals`` (time, added,
    cancelled) arrive, until every robot is idle with nothing left to arrive, or ``horizon``."""
    d = _Drive(live, speed)
    pending = sorted(arrivals, key=lambda e: e[0])
    while True:
        d.start_idle()
        driving = sorted((d.eta(r), aid) for aid, r in d.robots.items() if r.target is not None)
        next_event = pending[0][0] if pending else math.inf
        tn = min(driving[0][0] if driving else math.inf, next_event)
        if not math.isfinite(tn) or tn > horizon:
            break
        d.advance(tn)
        if driving and driving[0][0] <= next_event:
            d.arrive(driving[0][1])
        else:
            _, add, cancel = pending.pop(0)
            d.event(add, cancel)
    out = d.out
    out.t_end = d.t
    out.undone = [tid for tid in live.scn.task_ids if tid not in out.waits]
    return out
