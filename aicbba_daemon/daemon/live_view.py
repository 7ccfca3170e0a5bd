"""The live view of a running swarm (``aicbba swarm status``), derived from what the agents say.

A :class:`SwarmWatch` listens to the swarm's liveliness tokens, beats and plans, asks the agents'
queryables for their current plans, and learns the mission (its agents and tasks) from the
``held/<id>`` queryable of an agent that runs it, so it needs no orchestrator. Its
:meth:`~SwarmWatch.view` derives, never trusts:

- an agent is ``live`` (token present and a beat heard within :data:`SILENT_AFTER_S` or the
  mission's heartbeat timeout, whichever is longer), ``silent`` (token, no beat) or ``gone`` (in
  the mission, no token);
- a task's owner is the agent whose plan holds it (``done``: whose plan lists it finished); a
  task in two plans is a conflict; the last plan of a ``gone`` agent holds nothing (the others
  release its tasks: at once, its executing ones after the takeover delay);
- the swarm is ``agreed`` when every agent of the mission is live, has a plan of the mission that
  says agreed, all these plans carry one digest and no task is in two plans. Live agents whose
  agreed plans carry different digests are ``partitioned`` (groups that settled apart).

Exit code (docs/cli.md): 0 agreed, 1 not agreed, 3 silent, gone or partitioned agents.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from ..core.model import Scenario, relocated
from ..core.scoring import path_problems
from ..core.validate import scenario_from_dict
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.plans import Plan, decode_plan
from ..transport.wire import Mission, WireError, decode_mission

#: An agent with a token is ``silent`` when no beat of it was heard for this long (or the
#: mission's heartbeat timeout, if longer).
SILENT_AFTER_S = 1.0
FETCH_S = 1.0


class SwarmWatch:
    """The live state of swarm ``keys.swarm`` as heard on ``transport`` (see the module doc)."""

    def __init__(self, transport: Transport, keys: SwarmKeys, clock: Callable[[], float] = time.monotonic) -> None:
        self.transport, self.keys, self.clock = transport, keys, clock
        self._lock = threading.Lock()
        self.tokens: set[str] = set()
        self.plans: dict[str, Plan] = {}
        self.beats: dict[str, float] = {}
        self.missions: dict[str, tuple[Mission, Scenario]] = {}
        self.refused: Counter[str] = Counter()
        self.since = clock()
        self._news = threading.Event()  # a plan or a token changed since the last :meth:`wait`

    def start(self) -> SwarmWatch:
        """Subscribe and ask for the current plans."""
        t, k = self.transport, self.keys
        t.watch_tokens(k.alive(), self._on_token)
        t.subscribe(k.beat(), self._on_beat)
        t.subscribe(k.plan(), self._on_plan)
        for payload in t.fetch(k.plan(), FETCH_S):
            self._on_plan("", payload)
        return self

    def _on_token(self, key: str, alive: bool) -> None:
        aid = SwarmKeys.last_chunk(key)
        with self._lock:
            (self.tokens.add if alive else self.tokens.discard)(aid)
        self._news.set()

    def _on_beat(self, key: str, payload: bytes) -> None:
        with self._lock:
            self.beats[SwarmKeys.last_chunk(key)] = self.clock()

    def _on_plan(self, key: str, payload: bytes) -> None:
        try:
            plan = decode_plan(payload, agent=SwarmKeys.last_chunk(key) if key else None)
        except WireError:
            with self._lock:
                self.refused["invalid_plan"] += 1
            return
        with self._lock:
            old = self.plans.get(plan.agent)
            if old is None or plan.revision > old.revision:
                self.plans[plan.agent] = plan
        self._news.set()

    def wait(self, timeout_s: float) -> bool:
        """Wait until a plan or a token changed (since the last call), at most ``timeout_s``;
        whether one did. A caller that judges the view after each change needs no polling."""
        news = self._news.wait(max(0.0, timeout_s))
        self._news.clear()
        return news

    def mission(self) -> str | None:
        """The mission most live agents' plans are of (None: no plan heard yet)."""
        with self._lock:
            counts = Counter(p.mission for a, p in self.plans.items() if a in self.tokens)
        return counts.most_common(1)[0][0] if counts else None

    def held(self, mission: str) -> tuple[Mission, Scenario] | None:
        """``mission`` and its scenario, fetched once from an agent that runs it (None: no answer)."""
        if mission in self.missions:
            return self.missions[mission]
        with self._lock:
            holders = [a for a, p in self.plans.items() if p.mission == mission and a in self.tokens]
        for aid in holders[:3]:
            for payload in self.transport.fetch(self.keys.held(aid), FETCH_S):
                try:
                    m = decode_mission(payload)
                    if m.mission_id != mission:
                        continue
                    self.missions[mission] = (m, scenario_from_dict(m.scenario))
                    return self.missions[mission]
                except (WireError, ValueError):
                    self.refused["invalid_mission"] += 1
        return None

    def knows(self, mission: Mission) -> None:
        """``mission`` is one this process announces: held without asking an agent for it."""
        self.missions[mission.mission_id] = (mission, scenario_from_dict(mission.scenario))

    def settled_in(self, timeout_s: float) -> None:
        """Wait until every agent with a token has a plan and was heard, or ``timeout_s`` passed."""
        end = self.clock() + timeout_s
        while self.clock() < end:
            with self._lock:
                if self.tokens and all(a in self.plans and a in self.beats for a in self.tokens):
                    return
            time.sleep(0.05)

    def view(self, judge: bool = True) -> dict[str, Any]:
        """The contract's ``swarm status`` object (docs/cli.md), with ``exit_code`` and counts;
        ``judge=False`` leaves the plans' feasibility unjudged (``infeasible`` empty), for a caller
        that asks only whether the swarm agreed (:func:`.tasks.took`), as often as plans come."""
        mission = self.mission()
        known = self.held(mission) if mission else None
        now = self.clock()
        with self._lock:
            tokens, beats = set(self.tokens), dict(self.beats)
            plans = {a: p for a, p in self.plans.items() if p.mission == mission}
        scn = known[1] if known else None
        dead_s = known[0].dead_ms / 1000.0 if known else SILENT_AFTER_S
        ids = list(scn.agent_ids) if scn else sorted(tokens | set(plans))
        quiet_s = max(SILENT_AFTER_S, dead_s)
        agents: dict[str, Any] = {}
        for aid in ids:
            heard = beats.get(aid, self.since if now - self.since < quiet_s else -1e18)
            state = "gone" if aid not in tokens else ("live" if now - heard <= quiet_s else "silent")
            plan = plans.get(aid)
            executing = next((t.id for t in plan.tasks if t.state == "executing"), None) if plan else None
            agents[aid] = {
                "state": state,
                "plan": [t.id for t in plan.tasks] if plan else [],
                "executing": executing,
                "revision": plan.revision if plan else None,
                "agreed": plan.agreed if plan else False,
                "hold": plan.hold if plan else False,
                "digest": plan.digest if plan else None,
                "done": list(plan.done) if plan else [],
                "banked": plan.banked if plan else 0.0,
                "at": list(plan.at) if plan and plan.at is not None else None,
                "energy": plan.energy if plan else None,
            }
        owners: dict[str, list[str]] = {}
        for aid, plan in plans.items():
            if agents.get(aid, {}).get("state") == "gone":  # its last plan is history: the others release it
                continue
            for t in plan.tasks:
                owners.setdefault(t.id, []).append(aid)
        finished = {t: a for plan in plans.values() for t, a in plan.finished.items()}
        task_ids = list(scn.task_ids) if scn else sorted(set(owners) | set(finished))
        tasks = {}
        for tid in task_ids:
            held = owners.get(tid, [])
            running = any(agents[a]["executing"] == tid for a in held)
            state = "open" if not held else ("executing" if running else "planned")
            if tid in finished and not held:
                state, held = "done", [finished[tid]]
            tasks[tid] = {"owner": held[0] if len(held) == 1 else None, "state": state, "holders": held}
        conflicts = sorted(t for t, held in owners.items() if len(held) > 1)
        live = [a for a in ids if agents[a]["state"] == "live"]
        infeasible = {a: why for a in live if judge and a in plans and scn and (why := plan_problems(scn, plans[a]))}
        digests = {plans[a].digest for a in live if a in plans and plans[a].agreed}
        partitioned = len(digests) > 1
        agreed = bool(live) and len(live) == len(ids) and not conflicts and len(digests) == 1
        agreed = agreed and all(a in plans and plans[a].agreed for a in live)
        troubled = len(live) < len(ids) or partitioned
        return {
            "swarm": self.keys.swarm,
            "mission": mission,
            "parent": known[0].parent if known else None,
            "revision": max((p.revision for p in plans.values()), default=0),
            "agreed": agreed,
            "partitioned": partitioned,
            "conflicts": conflicts,
            "infeasible": infeasible,
            "agents": agents,
            "tasks": tasks,
            "refused": dict(self.refused),
            "exit_code": 1 if infeasible else (0 if agreed else (3 if troubled else 1)),
        }


def plan_problems(scn: Scenario, plan: Plan) -> list[str]:
    """Why ``plan`` breaks its agent's budget, capacity or capabilities (empty: it does not),
    judged as its agent plans (docs/live.md, "Robots execute"): from where its robot last
    reported itself, with the energy it reported left and its done tasks lying there; without a
    report, from the mission's start through its done tasks. Tasks the mission lacks are not
    judged here (a retired task back is a violation of its own)."""
    i = scn.agent_index.get(plan.agent)
    if i is None:
        return []
    done = [scn.task_index[t] for t in plan.done if t in scn.task_index]
    path = done + [scn.task_index[t.id] for t in plan.tasks if t.id in scn.task_index]
    problem = scn.problem
    if plan.at is not None:
        energy = float(problem.energy[i]) if plan.energy is None else float(plan.energy)
        problem = relocated(problem, i, plan.at, energy, passed=done)
    return path_problems(problem, i, path)


def read_swarm(transport: Transport, keys: SwarmKeys, listen_s: float = 1.5) -> dict[str, Any]:
    """One view of the swarm: listen until every agent with a token was heard (at most ``listen_s``)."""
    watch = SwarmWatch(transport, keys).start()
    watch.settled_in(listen_s)
    return watch.view()
