"""A plan judged feasible as its agent plans it (``live_view.plan_problems``), pure."""

from __future__ import annotations

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.live_view import plan_problems
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.plans import Plan, PlannedTask


def _plan(scn, aid, tasks, done=(), at=None, energy=None) -> Plan:
    planned = tuple(PlannedTask(id=t, position=(0.0, 0.0), reward=1.0) for t in tasks)
    return Plan(
        agent=aid,
        mission="m",
        revision=1,
        agreed=True,
        digest="d",
        tasks=planned,
        done=tuple(done),
        at=at,
        energy=energy,
    )


def test_a_plan_is_judged_from_where_its_robot_reported_itself():
    """The agreed path from the mission's start is feasible; the same path from a report far away
    with little energy left breaks the budget; done tasks lie at the report and count toward the
    capacity; a task the mission lacks is left to the retired-task rule."""
    scn = generate("tight", 3, 12, seed=4)
    aid, path = max(solve(scn, "cbba", "H2").assignment.items(), key=lambda kv: len(kv[1]))
    assert len(path) >= 2
    assert plan_problems(scn, _plan(scn, aid, path)) == []
    far = tuple(-1000.0 for _ in scn.agents[scn.agent_index[aid]].start)
    why = plan_problems(scn, _plan(scn, aid, path, at=far, energy=5.0))
    assert why and why[0].startswith("energy")
    assert plan_problems(scn, _plan(scn, aid, path[:1], at=far, energy=5.0)), "one task far away is too far too"
    cap = int(scn.problem.capacity[scn.agent_index[aid]])
    done, more = scn.task_ids[:cap], scn.task_ids[cap]
    assert plan_problems(scn, _plan(scn, aid, [], done=done, at=far, energy=1e9)) == [], "done tasks lie at the report"
    over = plan_problems(scn, _plan(scn, aid, [more], done=done, at=far, energy=1e9))
    assert any("capacity" in w for w in over)
    assert plan_problems(scn, _plan(scn, aid, ["nope"])) == []
