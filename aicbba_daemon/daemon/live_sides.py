"""A live run under a partition (``partition`` and ``heal`` events, docs/live.md, "Live runs").

The orchestrator cannot cut the network between the agents, so a partition is emulated where
the static fault schedules are: in the agents. A ``partition`` event is a child mission with the
same tasks whose ``fault.schedule`` starts with the partition (``at_s`` 0: in force from each
agent's receipt), a ``heal`` a child without it; the task events announced meanwhile carry the
partition on, since a child's schedule is its parent's rebased to the child's receipt
(``faultplan.rebase_schedule``). Each agent then drops the bids and beats of the agents on the
other side (``MissionRun.apply``).

While a partition is in force each side agrees on its own: a side has agreed when each of its
live agents' plans is of the mission and says agreed, they carry one digest and no task is in
two plans of the side. The same task may be in a plan on each side (neither hears the other's
claim); the heal merges them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..transport.wire import Mission
from .faultplan import Groups, rebase_schedule
from .tasks import of_mission, took

Sides = dict[str, int]


def sides_of(groups: Groups, agent_ids: Sequence[str]) -> Sides:
    """Each agent's side: the index of its group, the agents no group names forming one more
    (as ``fault.schedule`` reads a partition); ValueError naming an unknown agent."""
    known = set(agent_ids)
    out: Sides = {}
    for k, g in enumerate(groups):
        for a in g:
            if a not in known:
                raise ValueError(f"partition: unknown agent '{a}'")
            out[a] = k
    rest = [a for a in agent_ids if a not in out]
    out.update((a, len(groups)) for a in rest)
    return out


def split_schedule(mission: Mission, elapsed_s: float, sides: Sides | None) -> list[dict[str, Any]]:
    """The ``fault.schedule`` of the child that starts (``sides``) or heals (None) a partition,
    ``elapsed_s`` after ``mission`` was announced: the parent's rebased, its partition in force
    replaced."""
    rest = [e for e in rebase_schedule(mission.fault.get("schedule", ()), elapsed_s) if "partition" not in e]
    if sides is None:
        return rest
    index = {a["id"]: i for i, a in enumerate(mission.scenario["agents"])}
    groups = [sorted(index[a] for a, s in sides.items() if s == k) for k in sorted(set(sides.values()))]
    return sorted([{"at_s": 0.0, "partition": groups}, *rest], key=lambda e: e["at_s"])


def side_conflicts(view: Mapping[str, Any], sides: Sides) -> list[str]:
    """The tasks in two plans of live agents on one side (sorted)."""
    seen: dict[tuple[int, str], str] = {}
    out: set[str] = set()
    for aid, row in view["agents"].items():
        if row["state"] != "live":
            continue
        for t in row["plan"]:
            if seen.setdefault((sides.get(aid, -1), t), aid) != aid:
                out.add(t)
    return sorted(out)


def sides_took(view: dict[str, Any], mission_id: str | None, sides: Sides | None) -> bool:
    """Whether the swarm agreed (``tasks.took``), or each side on its own while ``sides`` are
    in force (see the module doc)."""
    if sides is None:
        return took(view, mission_id)
    live = [a for a, v in view["agents"].items() if v["state"] == "live"]
    if not live or side_conflicts(view, sides) or (mission_id is not None and not of_mission(view, mission_id)):
        return False
    if not all(view["agents"][a]["agreed"] for a in live):
        return False
    digests = {(sides.get(a, -1), view["agents"][a]["digest"]) for a in live}
    return len(digests) == len({s for s, _ in digests})
