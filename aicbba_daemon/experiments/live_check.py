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

Under a partition (from its event's put until its heal was agreed; sides as its row names them,
the agents it does not name forming one more) each side agrees on its own, so the rules hold
per side: one holder within a side whose live agents agreed (one digest); a done task back in
an agreed plan of its finisher's side; a task done by agents of two sides, or held on the other
side while its agent executes it, is the partition's price and no violation, with one
exception: a task its agent was seen executing before the partition may be taken on the other
side only once the partition lasted the row's ``takeover_s`` (the silence timeout and the
takeover delay: a lock holds that long whatever the network does).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from .campaign_check import lacking, path_length

#: How much later than a refused cancel the trace may first show its task done (s).
REFUSAL_SLACK_S = 0.5


def _agreed(view: Mapping[str, Any], side: Sequence[str] | None = None) -> bool:
    """Whether the live agents (of ``side``, if given) all agreed on one digest."""
    live = [r for a, r in view["agents"].items() if r["state"] == "live" and (side is None or a in side)]
    return bool(live) and all(r["agreed"] for r in live) and len({r["digest"] for r in live}) == 1


@dataclass(frozen=True)
class Split:
    """A partition as its rows say: put at ``start``, healed (agreed) by ``end``; ``sides``."""

    start: float
    end: float
    sides: tuple[tuple[str, ...], ...]
    takeover_s: float

    def apart(self, t: float, a: str, b: str) -> bool:
        """Whether ``a`` and ``b`` are on two sides of this partition at ``t``."""
        if not self.start <= t <= self.end:
            return False
        return next(k for k, g in enumerate(self.sides) if a in g) != next(
            k for k, g in enumerate(self.sides) if b in g
        )


def _splits(agents: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> list[Split]:
    out: list[Split] = []
    for r in rows:
        if r.get("event") == "partition":
            groups = tuple(tuple(g) for g in r.get("what", []))
            rest = tuple(a for a in agents if not any(a in g for g in groups))
            out.append(Split(float(r["t_s"]), math.inf, groups + ((rest,) if rest else ()), float(r["takeover_s"])))
        elif r.get("event") == "heal" and out and r.get("agreed"):
            out[-1] = replace(out[-1], end=float(r["t_s"]) + float(r.get("elapsed_s") or 0.0))
    return out


def _sides_at(splits: Sequence[Split], t: float) -> Split | None:
    return next((s for s in splits if s.start <= t <= s.end), None)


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


def _moved(
    prev: Mapping[str, Any],
    view: Mapping[str, Any],
    held: Mapping[str, list[str]],
    split: Split | None,
    since: Mapping[tuple[str, str], float],
) -> list[str]:
    """Executing tasks of ``prev`` that ``view`` shows in another agent's plan, their agent live
    and not having given them up (they are neither in its plan nor done); across a partition
    (``split``) only a task executing since before it (``since``: when each agent was first seen
    executing each task), taken before the partition lasted its ``takeover_s``."""
    out = []
    t_s = float(view["t_s"])
    for aid, r in prev["agents"].items():
        t = r.get("executing")
        now = view["agents"].get(aid, {})
        if t is None or now.get("state") != "live" or t in now.get("done", []):
            continue
        kept = t in now.get("plan", [])
        early = split is not None and since[(aid, t)] < split.start and t_s < split.start + split.takeover_s
        bad = [
            b
            for b in held.get(t, [])
            if b != aid and (early if split is not None and split.apart(t_s, aid, b) else not kept)
        ]
        if bad:
            out.append(f"at {view['t_s']} s: executing task {t} of {aid} (live) moved to {bad[0]}")
    return out


def _one_holder(view: Mapping[str, Any], split: Split | None, held: Mapping[str, list[str]]) -> list[str]:
    """Tasks in two live plans of an agreed view, or of a side that agreed on its own."""
    out = []
    for side in [None] if split is None or _agreed(view) else split.sides:
        if _agreed(view, side):
            out += [
                f"at {view['t_s']} s: task {t} in the plans of {', '.join(h)}"
                for t, all_ in held.items()
                if len(h := [a for a in all_ if side is None or a in side]) > 1
            ]
    return out


def _done_once(
    view: Mapping[str, Any], split: Split | None, done_by: dict[str, str], twice: set[tuple[str, str]]
) -> list[str]:
    """Tasks done by a second agent (not on the other side of a partition in force when it was
    first seen done: then it is kept in ``twice``); ``done_by``: each task's first finisher."""
    out = []
    t_s = float(view["t_s"])
    for aid, r in view["agents"].items():
        for t in r["done"]:
            first = done_by.setdefault(t, aid)
            if first == aid or (t, aid) in twice:
                continue
            if split is not None and split.apart(t_s, aid, first):
                twice.add((t, aid))
            else:
                out.append(f"at {t_s} s: task {t} done by {aid} and by {first}")
    return out


def check_live(
    scenario: Mapping[str, Any], trace: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]]
) -> list[str]:
    """The live rules' violations in a run's ``trace`` (views in time order: ``t_s``, ``agents``
    with ``state``, ``plan``, ``executing``, ``done``, ``agreed``, ``digest``, ``at``, ``energy``)
    and its event ``rows`` (``event``, ``what``, ``t_s``, ``elapsed_s``, ``agreed``; an ``add``
    with its ``tasks``), for the mission of ``scenario``; empty when it kept every rule."""
    tasks, retired, out = _events(scenario, rows, _done_at(trace))
    splits = _splits([a["id"] for a in scenario["agents"]], rows)
    done_by: dict[str, str] = {}
    twice: set[tuple[str, str]] = set()  # (task, agent): done on the other side of a partition too
    since: dict[tuple[str, str], float] = {}  # (agent, task): first seen executing
    prev: Mapping[str, Any] | None = None
    for view in trace:
        t_s = float(view["t_s"])
        split = _sides_at(splits, t_s)
        held = _holders(view)
        out += _one_holder(view, split, held)
        out += [f"at {t_s} s: retired task {t} in a plan" for t, gone in retired.items() if t_s > gone and t in held]
        for aid, r in view["agents"].items():
            if r.get("executing"):
                since.setdefault((aid, r["executing"]), t_s)
        out += _done_once(view, split, done_by, twice)
        for aid, r in view["agents"].items():
            if r["state"] != "live" or not r["agreed"]:
                continue
            out += [
                f"at {t_s} s: done task {t} back in an agreed plan"
                for t in r["plan"]
                if t in done_by and not (split is not None and split.apart(t_s, aid, done_by[t]))
            ]
        if prev is not None:
            out += _moved(prev, view, held, split, since)
        prev = view
    if not trace:
        return [*out, "no view was traced"]
    last = trace[-1]
    split = _sides_at(splits, float(last["t_s"]))
    live = {a for a, r in last["agents"].items() if r["state"] == "live"}
    sides = [g for g in split.sides if live & set(g)] if split else []  # a side with nobody live agrees on nothing
    if not _agreed(last) and not (sides and all(_agreed(last, g) for g in sides)):
        out.append("the last view is not agreed")
    for aid, r in last["agents"].items():
        if r["state"] == "live":
            out += _feasible(scenario, tasks, aid, r)
    return sorted(dict.fromkeys(out))
