"""Robots that drive along their plans (``swarm run --drive SPEED``, docs/live.md, "Live runs").

A :class:`Driver` moves every live agent's robot at ``speed`` units a second: it starts the
first task of its agreed plan (``started`` on ``progress/<id>``, put again every
:data:`~.tasks.REPUT_S` until the plan shows it executing), drives to it, says ``done`` on
arrival (until the plan lists it done), reports its position and the energy left, then takes
the next. It keeps ``executing`` (task -> agent) for the live run's judging, the reward banked
over time and when each task was confirmed done.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..core.model import Scenario
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.plans import Progress, encode_progress
from .tasks import REPUT_S


@dataclass
class RobotState:
    """A driven robot: where it is, the energy it has left, what it drives to or waits on."""

    pos: list[float]
    energy: float
    epd: float
    target: str | None = None  # the executing task it drives to
    waiting: str | None = None  # a task it said done, until its plan lists it done
    asked: str | None = None  # a task it asked to start, until its plan shows it executing
    last_put: float = -math.inf
    moved_at: float | None = None  # when it last moved (its speed is per second of this clock)
    report_due: bool = False  # its agent started again: report where it is first


class Driver:
    """The robots of a live run at ``speed`` (None: nobody drives), putting on ``transport``."""

    def __init__(
        self,
        transport: Transport,
        keys: SwarmKeys,
        speed: float | None,
        executing: dict[str, str],
        clock: Callable[[], float],
        t0: float,
    ) -> None:
        self.transport, self.keys, self.speed, self.executing = transport, keys, speed, executing
        self.clock, self.t0 = clock, t0
        self.robots: dict[str, RobotState] = {}
        self.timeline: list[dict[str, Any]] = []
        self.done_at: dict[str, float] = {}  # task -> seconds from t0 when its robot's plan listed it done

    def tick(self, view: dict[str, Any], mission: str, scn: Scenario) -> None:
        """Move every live agent's robot on by the time since its last move (view: the live view)."""
        if self.speed is None:
            return
        now = self.clock()
        for aid, row in view["agents"].items():
            if row["state"] != "live":
                continue
            r = self.robots.get(aid)
            if r is None and aid in scn.agent_index:
                agent = scn.agents[scn.agent_index[aid]]
                r = self.robots[aid] = RobotState(list(agent.start), agent.energy, agent.energy_per_distance)
            if r is not None:
                self._drive(aid, r, row, mission, scn, now)
        banked = sum(row.get("banked", 0.0) for row in view["agents"].values())
        if not self.timeline or self.timeline[-1]["banked"] != banked:
            self.timeline.append({"t_s": round(now - self.t0, 3), "banked": banked})

    def restarted(self, aid: str) -> None:
        """Agent ``aid`` started again with a fresh view: its robot drops what it drove to or
        waited on, stays where it is, and reports its position and energy at once."""
        r = self.robots.get(aid)
        if r is not None:
            r.target = r.waiting = r.asked = None
            r.last_put, r.moved_at, r.report_due = -math.inf, None, True

    def _put(self, r: RobotState, p: Progress, now: float) -> None:
        if now - r.last_put >= REPUT_S:
            self.transport.put(self.keys.progress(p.agent), encode_progress(p))
            r.last_put = now

    def _drive(self, aid: str, r: RobotState, row: dict[str, Any], mission: str, scn: Scenario, now: float) -> None:
        if r.report_due:  # until its plan carries the report
            left = max(0.0, r.energy) if math.isfinite(r.energy) else None
            self._put(r, Progress(agent=aid, mission=mission, event="report", position=tuple(r.pos), energy=left), now)
            r.report_due = row["at"] != list(r.pos)
            return
        if r.waiting is not None and r.waiting not in row["done"] and r.waiting not in row["plan"]:
            r.waiting = None  # its agent no longer holds the task (it was finished by another's earlier life)
        if r.waiting is not None:
            if r.waiting in row["done"]:
                self.done_at.setdefault(r.waiting, round(now - self.t0, 3))
                r.waiting, r.last_put = None, -math.inf
                left = max(0.0, r.energy) if math.isfinite(r.energy) else None
                where = tuple(r.pos)
                self._put(r, Progress(agent=aid, mission=mission, event="report", position=where, energy=left), now)
            else:
                self._put(r, Progress(agent=aid, mission=mission, event="done", task=r.waiting), now)
            return
        if r.target is None and row["executing"]:
            r.target, r.asked = row["executing"], None
            self.executing[r.target] = aid
        if r.target is not None:
            if r.target not in scn.task_index or r.target not in row["plan"]:  # cancelled or taken from it
                self.executing.pop(r.target, None)
                r.target = None
                return
            goal = scn.tasks[scn.task_index[r.target]].position
            gap = math.dist(r.pos, goal)
            dt = min(1.0, now - (now if r.moved_at is None else r.moved_at))  # a stalled loop does not teleport
            r.moved_at = now
            step = min(gap, (self.speed or 0.0) * dt)
            if gap > 0:
                r.pos = [p + (g - p) * step / gap for p, g in zip(r.pos, goal)]
            r.energy -= step * r.epd
            if step >= gap:
                self.executing.pop(r.target, None)
                r.waiting, r.target, r.last_put, r.moved_at = r.target, None, -math.inf, None
                self._put(r, Progress(agent=aid, mission=mission, event="done", task=r.waiting), now)
            return
        if row["plan"] and row["agreed"] and not row.get("hold"):  # starts on hold: a silent agent may be cut off
            first = row["plan"][0]
            if r.asked != first:
                r.asked, r.last_put = first, -math.inf
            self._put(r, Progress(agent=aid, mission=mission, event="started", task=first), now)

    def busy(self, view: dict[str, Any]) -> bool:
        """Whether a driven robot still has work: a task to drive to, a done to confirm, a plan."""
        if self.speed is None:
            return False
        live = [a for a, v in view["agents"].items() if v["state"] == "live"]
        return any(view["agents"][a]["plan"] or (a in self.robots and self.robots[a].waiting is not None) for a in live)
