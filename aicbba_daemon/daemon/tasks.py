"""Task events on a running swarm: ``aicbba task add`` and ``aicbba task cancel`` (docs/live.md).

The mission lives in the agents. An event learns the current mission from them (the mission most
live agents' plans are of, fetched from one agent's ``held/<id>``), derives its child mission:
the parent's tasks minus the cancelled ones, then the added ones, the cancelled ids appended to
the mission's ``retired`` list (ids are never used again), ``parent`` and ``revision`` set, and
announces it on ``mission`` (put again every :data:`REPUT_S` and served by a queryable until the
swarm took it). Agents on the parent carry their state into the child by its replan policy
(``session/carry.py``), so only new or freed tasks are auctioned under ``keep``. The event is
done when every live agent's plan is of the child mission, says agreed, all carry one digest and
no task is in two plans.
"""

from __future__ import annotations

import re
import secrets
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import replace
from typing import Any

from ..core.validate import scenario_from_dict
from ..session.carry import child_tasks
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.wire import MAX_MISSION_TASKS, MAX_RETIRED, Mission, check_replan, encode_mission
from .live_view import SwarmWatch

REPUT_S = 0.5


class TaskError(ValueError):
    """A task event that cannot apply (a duplicate or retired id, an unknown task): exit 2."""


def child_mission(
    parent: Mission,
    add: Sequence[dict[str, Any]] = (),
    cancel: Sequence[str] = (),
    replan: str = "keep",
    done: Collection[str] = (),
    schedule: Sequence[dict[str, Any]] | None = None,
) -> Mission:
    """The child of ``parent`` with the tasks ``add`` (section 2's task objects) added and the
    task ids ``cancel`` retired; TaskError (naming the field) when the event cannot apply
    (``done``: the tasks robots finished, as the agents' plans say; those cannot be cancelled).
    ``schedule``: the child's ``fault.schedule`` (timed from the child's receipt, as every
    schedule is: ``faultplan.rebase_schedule``); None keeps the parent's as it is."""
    check_replan(replan, "--replan")
    tasks = list(parent.scenario.get("tasks", []))
    current = {t.get("id") for t in tasks if isinstance(t, dict)}
    retired, seen = set(parent.retired), set()
    for i, t in enumerate(add):
        tid = t.get("id") if isinstance(t, dict) else None
        if not isinstance(tid, str):
            raise TaskError(f"tasks[{i}].id: missing (every task needs an id)")
        if tid in retired:
            raise TaskError(f"tasks[{i}].id: '{tid}' was retired in this mission (ids are never used again)")
        if tid in current or tid in seen:
            raise TaskError(f"tasks[{i}].id: '{tid}' is already a task of mission {parent.mission_id}")
        seen.add(tid)
    for tid in cancel:
        if tid in retired:
            raise TaskError(f"id: task '{tid}' is already retired")
        if tid in done:
            raise TaskError(f"id: task '{tid}' is done (its reward is banked): it cannot be cancelled")
        if tid not in current:
            raise TaskError(f"id: unknown task '{tid}' (not in mission {parent.mission_id})")
    doc = {**parent.scenario, "tasks": child_tasks(tasks, cancel, list(add), key=lambda t: t.get("id"))}
    if len(doc["tasks"]) > MAX_MISSION_TASKS:
        raise TaskError(f"tasks: {len(doc['tasks'])} tasks, more than the agents' limit of {MAX_MISSION_TASKS}")
    if len(retired) + len(set(cancel)) > MAX_RETIRED:
        raise TaskError(f"id: more than {MAX_RETIRED} tasks retired in one mission")
    try:
        scn = scenario_from_dict(doc)
    except ValueError as exc:  # name the added task by its place in the event, not in the mission
        kept = len(doc["tasks"]) - len(add)
        raise TaskError(re.sub(r"^tasks\[(\d+)\]", lambda mt: f"tasks[{int(mt[1]) - kept}]", str(exc))) from None
    fault = dict(parent.fault)
    if schedule is not None:
        fault.pop("schedule", None)
        fault.update({"schedule": list(schedule)} if schedule else {})
    return replace(
        parent,
        mission_id=f"{scn.name[:40]}-{secrets.token_hex(4)}",
        fault=fault,
        scenario=doc,
        parent=parent.mission_id,
        revision=parent.revision + 1,
        retired=parent.retired + tuple(cancel),
        replan=replan,
        joined=(),  # agents that joined the parent are the child's own
    )


def of_mission(view: dict[str, Any], mission_id: str) -> bool:
    """Whether the live agents of ``view`` run mission ``mission_id``, or the form of it that
    newcomers joined meanwhile (its id ``<first 40 of mission_id>+<hash>``, ``mission_id`` its
    parent: a task event and a join at once end on that mission, docs/live.md)."""
    mission = view.get("mission") or ""
    return mission == mission_id or (view.get("parent") == mission_id and mission.startswith(mission_id[:40] + "+"))


def took(view: dict[str, Any], mission_id: str | None) -> bool:
    """Whether the live agents of ``view`` agreed (on mission ``mission_id``, or its joined form,
    when given): each one's plan is of it and says agreed, all carry one digest, no task is in
    two plans."""
    live = [a for a, v in view["agents"].items() if v["state"] == "live"]
    if not live or view["conflicts"] or (mission_id is not None and not of_mission(view, mission_id)):
        return False
    if not all(view["agents"][a]["agreed"] for a in live):
        return False
    return len({view["agents"][a]["digest"] for a in live}) == 1


def announce(
    transport: Transport,
    keys: SwarmKeys,
    watch: SwarmWatch,
    child: Mission,
    timeout_s: float,
    clock: Callable[[], float] = time.monotonic,
) -> tuple[bool, float, dict[str, Any]]:
    """Serve and put ``child`` until the live agents agreed on it (:func:`took`) or ``timeout_s``
    passed; whether they did, the seconds from the first put, and the last view (judged in full:
    the views looked at meanwhile leave feasibility out)."""
    payload = encode_mission(child)
    watch.knows(child)
    transport.serve(keys.mission, lambda: payload)
    transport.advertise(keys.mission)
    t0 = clock()
    next_put = t0
    while True:
        now = clock()
        if now >= next_put:
            transport.put(keys.mission, payload)
            next_put = now + REPUT_S
        view = watch.view(judge=False)
        if took(view, child.mission_id):
            return True, clock() - t0, watch.view()
        if now - t0 > timeout_s:
            return False, now - t0, watch.view()
        watch.wait(min(next_put, t0 + timeout_s) - clock() + 0.001)  # until a plan or token changes


def event_result(child: Mission, ok: bool, elapsed_s: float, view: dict[str, Any], **what: list[str]) -> dict[str, Any]:
    """What ``task add`` / ``cancel`` reports: the child mission, the tasks' owners, the outcome."""
    owners = {t: view["tasks"].get(t, {}).get("owner") for t in what.get("added", [])}
    return {
        "swarm": view["swarm"],
        "mission": child.mission_id,
        "parent": child.parent,
        "revision": child.revision,
        "replan": child.replan,
        **what,
        "owners": owners,
        "agreed": ok,
        "elapsed_s": round(elapsed_s, 4),
        "exit_code": 0 if ok else 1,
    }
