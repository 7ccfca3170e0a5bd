"""A live run: ``swarm run --events FILE [--drive SPEED]`` after the first agreed result
(docs/live.md, "Live runs").

The orchestrator carries out each scheduled event (``live_events.py``) at its time: task events
as child missions (put, and served by the orchestrator's ``mission`` queryable, until the swarm
took them), a robot's progress on its ``progress/<id>`` key (put until its agent's plan confirms
it), a join as a new agent process with the description, a leave as SIGTERM to the agent, a
partition or a heal as a child mission with the same tasks that starts or ends it
(``live_sides.py``: while split, agreement and judging are per side). With
``--drive SPEED`` every robot drives along its plan at SPEED units a second: it starts the
first task of its agreed plan, drives to it, says done on arrival and reports its position and
the energy left, then takes the next. After each event it waits until the swarm agrees again.

Everything is judged from the agents' plans (``live_view.SwarmWatch``), never from what the
orchestrator did: after each event, agreement (every live agent's plan of one mission, agreed,
one digest) and the violations of docs/live.md's rules: a task in two plans, a retired task back
in a plan, an executing task that moved while its robot's agent is live and did not fail it, a
plan its robot cannot carry out from where it last reported itself (budget, capacity,
capabilities).
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.missions import Mission
from ..transport.plans import Progress, encode_progress
from ..transport.wire import encode_mission
from .faultplan import rebase_schedule
from .live_events import LiveEvent
from .live_sides import Sides, side_conflicts, sides_of, sides_took, split_schedule
from .live_view import SwarmWatch
from .procs import AgentProcesses
from .robots import Driver
from .tasks import REPUT_S, TaskError, child_mission, of_mission


class SwarmLike(Protocol):
    """What a live run needs of the orchestrator's ``Swarm``: its session and keys, the agent
    processes it started (None: hand-started agents) and the payload its ``mission`` queryable serves."""

    payload: bytes | None
    published_at: float  # when its mission was first put (the clock of :class:`LiveRun`)

    @property
    def transport(self) -> Transport | None: ...

    @property
    def keys(self) -> SwarmKeys: ...

    @property
    def procs(self) -> AgentProcesses | None: ...


TICK_S = 0.05
#: What :meth:`LiveRun.look` keeps of each agent's row of a view, and at most how many views.
TRACED = ("state", "plan", "executing", "done", "agreed", "digest", "at", "energy")
TRACE_MAX = 20_000


class LiveRun:
    """The events of a live run on ``swarm`` (its session, keys, processes and queryable)."""

    def __init__(
        self,
        swarm: SwarmLike,
        events: tuple[LiveEvent, ...],
        drive: float | None,
        timeout_s: float,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        assert swarm.transport is not None
        self.swarm, self.transport, self.keys = swarm, swarm.transport, swarm.keys
        self.events, self.drive, self.timeout_s, self.clock = events, drive, timeout_s, clock
        self.watch = SwarmWatch(self.transport, self.keys, clock=clock).start()
        self.retired: set[str] = set()
        self.executing: dict[str, str] = {}  # task -> the agent whose robot executes it
        self.rows: list[dict[str, Any]] = []
        self.violations: list[str] = []
        self.trace: list[dict[str, Any]] = []  # every distinct view of the plans (see :meth:`look`)
        self.t0 = clock()
        self.sides: Sides | None = None  # each agent's side while a partition is in force
        self.announced_at = getattr(swarm, "published_at", self.t0)  # of the mission the agents run
        self.driver = Driver(self.transport, self.keys, drive, self.executing, clock, self.t0)

    # ------------------------------------------------------------------ views
    def look(self) -> dict[str, Any]:
        """The live view now; kept in :attr:`trace` (at most :data:`TRACE_MAX`) when the plans,
        states or agreement changed, for a checker of the live rules to read afterwards."""
        view = self.watch.view()
        rows = {a: {k: v[k] for k in TRACED} for a, v in view["agents"].items()}
        if len(self.trace) < TRACE_MAX and (not self.trace or self.trace[-1]["agents"] != rows):
            self.trace.append({"t_s": round(self.clock() - self.t0, 4), "mission": view["mission"], "agents": rows})
        return view

    def _mission(self, view: dict[str, Any]) -> tuple[Mission, Any] | None:
        return self.watch.held(view["mission"]) if view.get("mission") else None

    def agreed(self, view: dict[str, Any], mission: str | None = None) -> bool:
        """Every live agent's plan of one mission (``mission`` or its joined form, if given),
        agreed, one digest, no task in two plans (``tasks.took``); each side on its own while a
        partition is in force (``live_sides.sides_took``)."""
        return sides_took(view, mission, self.sides)

    def judge(self, view: dict[str, Any]) -> list[str]:
        """The violations an agreed view shows (see the module doc; while a partition is in
        force, a task in a plan on each side is none, and neither is an executing task held on
        the other side too)."""
        sides = self.sides
        conflicts = view["conflicts"] if sides is None else side_conflicts(view, sides)
        bad = [f"task {t} in two plans" for t in sorted(conflicts)]
        bad += [f"plan of {a} infeasible: {'; '.join(why)}" for a, why in sorted(view.get("infeasible", {}).items())]
        for aid, row in view["agents"].items():
            bad += [f"retired task {t} back in the plan of {aid}" for t in row["plan"] if t in self.retired]
        for t, aid in sorted(self.executing.items()):
            if t in self.retired:  # cancelled while its robot drove to it: it leaves every plan
                continue
            holders = view["tasks"].get(t, {}).get("holders", [])
            if sides is not None and aid in holders:
                continue
            owner = view["tasks"].get(t, {}).get("owner")
            if view["agents"].get(aid, {}).get("state") == "live" and owner != aid:
                bad.append(f"executing task {t} of {aid} moved to {owner}")
        return bad

    def wait_agreed(
        self, mission: str | None, until: Callable[[dict[str, Any]], bool] = lambda v: True
    ) -> dict[str, Any]:
        """Drive on until the swarm agrees (on ``mission``) and ``until`` holds, or the timeout."""
        start = self.clock()
        while True:
            view = self.look()
            ok = self.agreed(view, mission) and until(view)
            if ok or self.clock() - start > self.timeout_s:
                return {"view": view, "agreed": ok, "elapsed_s": round(self.clock() - start, 4)}
            self._tick(view)
            time.sleep(TICK_S)

    # ------------------------------------------------------------------ events
    def _put_mission(self, child: Mission) -> None:
        self.swarm.payload = payload = encode_mission(child)  # the orchestrator's queryable serves it
        self.transport.put(self.keys.mission, payload)
        self.announced_at = self.clock()

    def _announce(self, child: Mission) -> dict[str, Any]:
        self._put_mission(child)
        last = self.clock()

        def reput(view: dict[str, Any]) -> bool:
            nonlocal last
            if self.clock() - last >= REPUT_S and not of_mission(view, child.mission_id):
                self.transport.put(self.keys.mission, encode_mission(child))
                last = self.clock()
            return True

        return self.wait_agreed(child.mission_id, reput)

    def _progress(self, p: Progress, confirmed: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
        data, last = encode_progress(p), -math.inf

        def put(view: dict[str, Any]) -> bool:
            nonlocal last
            if confirmed(view):
                return True
            if self.clock() - last >= REPUT_S:
                self.transport.put(self.keys.progress(p.agent), data)
                last = self.clock()
            return False

        return self.wait_agreed(None, put)

    def apply(self, ev: LiveEvent) -> dict[str, Any]:
        """Carry out one event and wait for the swarm to agree again; its row."""
        view = self.look()
        known = self._mission(view)
        row: dict[str, Any] = {"at_s": ev.at_s, "t_s": round(self.clock() - self.t0, 4), "event": ev.kind}
        if known is None:
            return {**row, "agreed": False, "why": "no mission held by the live agents"}
        mission = known[0]
        a = ev.args
        try:
            if ev.kind in ("add", "cancel"):
                add, cancel = (a, []) if ev.kind == "add" else ([], a)
                done = {t for t, v in view["tasks"].items() if v["state"] == "done"}
                schedule = rebase_schedule(mission.fault.get("schedule", ()), self.clock() - self.announced_at)
                child = child_mission(mission, add=add, cancel=cancel, replan=ev.replan, done=done, schedule=schedule)
                out = self._announce(child)
                self.retired |= set(cancel)
                row["what"] = [t["id"] for t in add] or cancel
            elif ev.kind in ("partition", "heal"):
                out = self._split(mission, a if ev.kind == "partition" else None)
                row["what"] = [list(g) for g in a] if ev.kind == "partition" else "all"
                row["takeover_s"] = 2 * mission.dead_ms / 1000.0  # silence timeout + takeover delay
            elif ev.kind in ("leave", "kill"):
                out = self._leave(a, view, hard=ev.kind == "kill")
                row["what"] = a
            elif ev.kind == "restart":
                out = self._restart(a)
                row["what"] = a
            elif ev.kind == "join":
                out = self._join(a, mission.mission_id)
                row["what"] = a["id"]
            else:
                out = self._robot_event(ev.kind, a, mission.mission_id)
                row["what"] = f"{a['agent']} {a.get('task', '')}".strip()
        except (TaskError, ValueError) as exc:
            return {**row, "agreed": False, "why": str(exc)}
        before, view = view, out["view"]
        bad = self.judge(view) if out["agreed"] else []
        self.violations += bad
        known = self._mission(view)
        if ev.kind in ("add", "cancel"):
            row["churn"] = churn(before, view, set(row["what"]))
        return {
            **row,
            "agreed": out["agreed"],
            "elapsed_s": out["elapsed_s"],
            "mission": view["mission"],
            "revision": known[0].revision if known else None,
            "violations": bad,
        }

    def _split(self, mission: Mission, groups: Any) -> dict[str, Any]:
        """Start a partition into ``groups`` (None: heal it) as a child mission with the same
        tasks (``live_sides``); agreed once each side (the swarm, after a heal) agreed on it."""
        ids = [a["id"] for a in mission.scenario["agents"]]
        sides = None if groups is None else sides_of(groups, ids)
        if sides is None and self.sides is None:
            raise ValueError("heal: no partition is in force")
        schedule = split_schedule(mission, self.clock() - self.announced_at, sides)
        child = child_mission(mission, schedule=schedule)
        self.sides = sides
        return self._announce(child)

    def _robot_event(self, kind: str, a: dict[str, Any], mission: str) -> dict[str, Any]:
        aid, task = a["agent"], a.get("task", "")
        if kind == "report":
            pos = tuple(float(x) for x in a["position"])
            p = Progress(agent=aid, mission=mission, event="report", position=pos, energy=a.get("energy"))
            return self._progress(p, lambda v: v["agents"].get(aid, {}).get("at") == list(pos))
        p = Progress(agent=aid, mission=mission, event=kind, task=task, reason=a.get("reason", ""))
        checks: dict[str, Callable[[dict[str, Any]], bool]] = {
            "started": lambda v: v["agents"].get(aid, {}).get("executing") == task,
            "done": lambda v: task in v["agents"].get(aid, {}).get("done", []),
            "failed": lambda v: task not in v["agents"].get(aid, {}).get("plan", [task]),
        }
        out = self._progress(p, checks[kind])
        if kind == "started":
            self.executing[task] = aid
        else:
            self.executing.pop(task, None)
        return out

    def _leave(self, aid: str, before: dict[str, Any], hard: bool = False) -> dict[str, Any]:
        """Stop agent ``aid`` (``hard``: SIGKILL, else SIGTERM); agreed again once it is gone and,
        if it held tasks, every live agent's digest moved on (they released it)."""
        procs = self.swarm.procs
        what = "kill" if hard else "leave"
        if procs is None or aid not in procs.procs:
            raise ValueError(f"{what}: no agent '{aid}' this run started")
        held = bool(before["agents"].get(aid, {}).get("plan"))
        digests = {a: r["digest"] for a, r in before["agents"].items()}
        if hard:
            procs.kill(aid)
        else:
            procs.signal(aid, signal.SIGTERM)
        for t in [t for t, a in self.executing.items() if a == aid]:
            del self.executing[t]  # gone past the takeover delay, it may move

        def released(v: dict[str, Any]) -> bool:
            if v["agents"].get(aid, {}).get("state") != "gone":
                return False
            live = [a for a, r in v["agents"].items() if r["state"] == "live"]
            return not held or all(v["agents"][a]["digest"] != digests.get(a) for a in live)

        return self.wait_agreed(None, released)

    def _restart(self, aid: str) -> dict[str, Any]:
        """Start stopped agent ``aid`` again; agreed once it is live on the swarm's mission."""
        procs = self.swarm.procs
        if procs is None or aid not in procs.procs:
            raise ValueError(f"restart: no agent '{aid}' this run started")
        if procs.procs[aid].poll() is None:
            raise ValueError(f"restart: agent '{aid}' is still running")
        procs.spawn(aid)
        self.driver.restarted(aid)
        return self.wait_agreed(None, lambda v: v["agents"].get(aid, {}).get("state") == "live")

    def _join(self, desc: dict[str, Any], before: str) -> dict[str, Any]:
        procs = self.swarm.procs
        if procs is None:
            raise ValueError("join: only a run that spawns its agents can start one")
        aid = desc["id"]
        path = Path(procs.logdir.name) / f"{aid}.describe.json"
        path.write_text(json.dumps(desc))
        procs.extra[aid] = ["--describe", str(path)]
        procs.spawn(aid)
        return self.wait_agreed(
            None, lambda v: v["mission"] != before and v["agents"].get(aid, {}).get("state") == "live"
        )

    def _tick(self, view: dict[str, Any]) -> None:
        known = self._mission(view)
        if known is not None:
            self.driver.tick(view, known[0].mission_id, known[1])

    # ------------------------------------------------------------------ the run
    def run(self) -> dict[str, Any]:
        """Every event at its time, driving meanwhile; then until the robots are idle (``--drive``)
        or the timeout; the live part of the result."""
        pending = list(self.events)
        horizon = (pending[-1].at_s if pending else 0.0) + self.timeout_s * (1 + len(pending))
        while True:
            now = self.clock() - self.t0
            view = self.look()
            if pending and now >= pending[0].at_s:
                self.rows.append(self.apply(pending.pop(0)))
                continue
            if not pending and not self.driver.busy(view):
                break
            if now > horizon:
                self.violations.append(f"the robots were not done within {horizon:.0f} s")
                break
            self._tick(view)
            time.sleep(TICK_S)
        final = self.wait_agreed(None)
        view = final["view"]
        bad = self.judge(view) if final["agreed"] else []
        self.violations += bad
        known = self._mission(view)
        ok = final["agreed"] and all(r["agreed"] for r in self.rows) and not self.violations
        return {
            "events": self.rows,
            "violations": self.violations,
            "agreed": final["agreed"],
            "mission": view["mission"],
            "revision": known[0].revision if known else None,
            "assignment": {a: list(v["plan"]) for a, v in view["agents"].items() if v["state"] == "live"},
            "done": {a: list(v["done"]) for a, v in view["agents"].items() if v["done"]},
            "banked": round(sum(v.get("banked", 0.0) for v in view["agents"].values()), 6),
            "timeline": self.driver.timeline,
            "done_at": self.driver.done_at,
            "exit_code": 0 if ok else 1,
        }


def churn(before: dict[str, Any], after: dict[str, Any], event: set[str]) -> list[str]:
    """The tasks of two live views (``swarm status`` objects) that changed hands: present in both,
    owned before, owned by another agent or nobody after (the event's own tasks, and tasks done
    meanwhile, aside)."""
    was, now = before["tasks"], after["tasks"]
    return sorted(
        t
        for t in set(was) & set(now) - event
        if was[t].get("owner") is not None
        and was[t].get("owner") != now[t].get("owner")
        and now[t].get("state") != "done"  # finished meanwhile by its robot: not moved
    )
