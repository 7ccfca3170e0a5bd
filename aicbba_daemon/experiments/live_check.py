"""An independent check of a live run, written from docs/live.md's rules and docs/formats.md alone.

It reads what a live run saw (the trace of every distinct view of the agents' plans, the events
it applied, the scenario as JSON) and nothing of the project's engine, session or judging code:

- **one holder**: in every view where the live agents agreed (each plan agreed, one digest), no
  task is in two live agents' plans;
- **retired stays retired**: a cancelled task is in no live agent's plan once its cancel was agreed;
- **done once**: a task in an agent's ``done`` list is never again in a live agent's agreed plan
  (the one a robot executes; an agent that has not heard of the finish yet may still list it in
  a plan that says not agreed, which a robot waits on) and is never done by another agent;
- **executing never moves**: a task executing in agent a's plan is next seen in another agent's
  plan only if a is not live then (or a gave it up first: the task left a's plan undone);
- **feasible at the end**: each live agent's final plan fits its energy (from where its robot
  last reported itself, with the energy it reported left, or from its start with its budget),
  capacity (done tasks count) and capabilities;
- **agreed at the end**: the last view is agreed, and no event failed to agree (a cancel refused
  because its task was finished is right when the trace saw the task done by then).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .campaign_check import lacking, path_length

#: How much later than a refused cancel the trace may first show its task done (s).
REFUSAL_SLACK_S = 0.5


def _agreed(view: Mapping[str, Any]) -> bool:
    live = [r for r in view["agents"].values() if r["state"] == "live"]
    return bool(live) and all(r["agreed"] for r in live) and len({r["digest"] for r in live}) == 1


def _holders(view: Mapping[str, Any]) -> dict[str, list[str]]:
    """The live agents whose plan holds each task (a gone or silent agent's last plan is stale)."""
    out: dict[str, list[str]] = {}
    for aid, r in view["agents"].items():
        if r["state"] != "live":
            continue
        for t in r["plan"]:
            out.setdefault(t, []).append(aid)
    return out


def _feasible(scenario: Mapping[str, Any], tasks: Mapping[str, Any], aid: str, row: Mapping[str, Any]) -> list[str]:
    agents = {a["id"]: a for a in scenario["agents"]}
    agent = agents.get(aid)
    if agent is None:
        return []
    plan = [t for t in row["plan"] if t in tasks]
    done = [t for t in row["done"] if t in tasks]
    out = []
    cap = agent.get("capacity")
    if cap is not None and len(plan) + len(done) > int(cap):
        out.append(f"infeasible: {aid} holds {len(plan)} tasks and did {len(done)}, capacity {cap}")
    out += lacking(aid, agent, tasks, plan)
    if row.get("at") is not None:  # from its report: the done legs are behind it
        start, points = list(row["at"]), [tasks[t]["position"] for t in plan]
        energy = row.get("energy")
        budget = agent.get("energy") if energy is None else energy
    else:
        start, points = agent["start"], [tasks[t]["position"] for t in done + plan]
        budget = agent.get("energy")
    length = path_length({**agent, "start": start}, points)
    used = float(agent.get("energy_per_distance", 1.0)) * length
    if budget is not None and math.isfinite(float(budget)) and used > float(budget) * (1 + 1e-6) + 1e-6:
        out.append(f"infeasible: {aid}'s plan needs {used:.3f} energy, it has {float(budget):.3f}")
    return out


def _done_at(trace: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """When each task was first seen in an agent's ``done`` list."""
    out: dict[str, float] = {}
    for view in trace:
        for r in view["agents"].values():
            for t in r["done"]:
                out.setdefault(t, float(view["t_s"]))
    return out


def _events(
    scenario: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], done_at: Mapping[str, float]
) -> tuple[dict, dict[str, float], list[str]]:
    """The mission's tasks with the added ones, each cancelled task's agreed time, and the events
    that failed; a cancel refused because its task was finished is right when the trace saw the
    task done by then (:data:`REFUSAL_SLACK_S` later at most: views are sampled)."""
    tasks = {t["id"]: t for t in scenario["tasks"]}
    retired: dict[str, float] = {}
    out = []
    for r in rows:
        if r.get("event") == "add":
            tasks.update((t["id"], t) for t in r.get("tasks", []))
        if r.get("event") == "cancel" and not r.get("agreed") and "is done" in str(r.get("why", "")):
            late = [t for t in r.get("what", []) if done_at.get(t, math.inf) > float(r["t_s"]) + REFUSAL_SLACK_S]
            if late:
                out.append(f"cancel at {r.get('at_s')} s refused as done, but {late[0]} was not done then")
            continue
        if not r.get("agreed"):
            out.append(f"event {r.get('event')} {r.get('what')} at {r.get('at_s')} s: not agreed ({r.get('why', '')})")
        elif r.get("event") == "cancel":
            retired.update((t, float(r["t_s"]) + float(r.get("elapsed_s") or 0.0)) for t in r.get("what", []))
    return tasks, retired, out


def _moved(prev: Mapping[str, Any], view: Mapping[str, Any], held: Mapping[str, list[str]]) -> list[str]:
    """Executing tasks of ``prev`` that ``view`` shows in another agent's plan, their agent live
    and not having given them up (they are neither in its plan nor done)."""
    out = []
    for aid, r in prev["agents"].items():
        t = r.get("executing")
        now = view["agents"].get(aid, {})
        if t is None or now.get("state") != "live" or t in now.get("plan", []) or t in now.get("done", []):
            continue
        others = [b for b in held.get(t, []) if b != aid]
        if others:
            out.append(f"at {view['t_s']} s: executing task {t} of {aid} (live) moved to {others[0]}")
    return out


def check_live(
    scenario: Mapping[str, Any], trace: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]]
) -> list[str]:
    """The live rules' violations in a run's ``trace`` (views in time order: ``t_s``, ``agents``
    with ``state``, ``plan``, ``executing``, ``done``, ``agreed``, ``digest``, ``at``, ``energy``)
    and its event ``rows`` (``event``, ``what``, ``t_s``, ``elapsed_s``, ``agreed``; an ``add``
    with its ``tasks``), for the mission of ``scenario``; empty when it kept every rule."""
    tasks, retired, out = _events(scenario, rows, _done_at(trace))
    done_by: dict[str, str] = {}
    prev: Mapping[str, Any] | None = None
    for view in trace:
        t_s = float(view["t_s"])
        held = _holders(view)
        if _agreed(view):
            out += [f"at {t_s} s: task {t} in the plans of {', '.join(h)}" for t, h in held.items() if len(h) > 1]
        out += [f"at {t_s} s: retired task {t} in a plan" for t, since in retired.items() if t_s > since and t in held]
        for aid, r in view["agents"].items():
            out += [
                f"at {t_s} s: task {t} done by {aid} and by {done_by[t]}"
                for t in r["done"]
                if done_by.setdefault(t, aid) != aid
            ]
        planned = {t for r in view["agents"].values() if r["state"] == "live" and r["agreed"] for t in r["plan"]}
        out += [f"at {t_s} s: done task {t} back in an agreed plan" for t in done_by if t in planned]
        if prev is not None:
            out += _moved(prev, view, held)
        prev = view
    if not trace:
        return [*out, "no view was traced"]
    last = trace[-1]
    if not _agreed(last):
        out.append("the last view is not agreed")
    for aid, r in last["agents"].items():
        if r["state"] == "live":
            out += _feasible(scenario, tasks, aid, r)
    return sorted(dict.fromkeys(out))
