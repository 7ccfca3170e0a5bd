"""A robot's reports of its position and the energy it has left (``session/progress.py``,
``report_position``), in process: the agent plans from there, its done tasks cost nothing more,
and its path is cut at the first task that no longer fits. Judged independently from the
reports (``sim.check.seen_from``): agreement, conflict-free, every path feasible from where its
robot is, the recomputed score equal to the reported one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import DONE_BID, NONE
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Task, relocated
from aicbba_daemon.core.scoring import path_length
from aicbba_daemon.session.progress import report_position
from aicbba_daemon.sim.check import component_problems
from aicbba_daemon.sim.live import LiveSimulation
from aicbba_daemon.sim.simulator import SimConfig

POLICIES = ("keep", "last:1", "full")


def test_relocated_costs_the_legs_from_the_position_and_nothing_for_the_passed_tasks():
    scn = generate("depot", 2, 6, seed=3)
    p, pos = scn.problem, np.array([7.0, -2.0])
    q = relocated(p, 0, tuple(pos), 50.0, passed=[4, 1])
    tp, end = p.task_pos, p.end[0]
    leg = lambda a, b: float(np.linalg.norm(a - b))  # noqa: E731
    # done tasks 4 and 1 lie at the position: start -> 4 -> 1 -> 2 -> 5 -> end costs pos -> 2 -> 5 -> end
    want = leg(pos, tp[2]) + leg(tp[2], tp[5]) + leg(tp[5], end)
    assert math.isclose(path_length(q, 0, [4, 1, 2, 5]), want)
    assert math.isclose(path_length(q, 0, [4, 1]), leg(pos, end))
    assert math.isclose(path_length(q, 0, []), leg(pos, end))
    assert q.energy[0] == 50.0 and q.energy[1] == p.energy[1]
    # the other agent's own legs are unchanged; only the passed tasks moved for it too
    assert math.isclose(path_length(q, 1, [2, 5]), path_length(p, 1, [2, 5]))


def _executing(live: LiveSimulation, holder: int, k: int) -> list[str]:
    """Start the first ``k`` tasks of ``holder``'s path; finish the first one."""
    aid, ids = live.scn.agent_ids[holder], live.scn.task_ids
    tasks = [ids[j] for j in live.outcome.paths[holder][:k]]
    for t in tasks:
        live.progress("started", aid, t)
    live.progress("done", aid, tasks[0])
    return tasks


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    family=st.sampled_from(["uniform", "depot", "tight", "clustered"]),
    n=st.integers(2, 5),
    m=st.integers(4, 14),
    seed=st.integers(0, 10_000),
    policy=st.sampled_from(POLICIES),
    frac=st.floats(0.0, 1.2),
    k=st.integers(1, 2),
)
def test_a_report_replans_from_the_robot_and_keeps_every_invariant(family, n, m, seed, policy, frac, k):
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, "H2", SimConfig(seed=seed), policy=policy)
    holder = next((i for i, p in enumerate(live.outcome.paths) if len(p) >= k), None)
    if holder is None:
        return
    aid, rng = scn.agent_ids[holder], np.random.default_rng(seed)
    tasks = _executing(live, holder, k)
    pos = np.array(scn.tasks[scn.task_index[tasks[0]]].position) + rng.normal(0, 5, 2)
    p = scn.problem
    home = float(p.epd[holder] * np.linalg.norm(pos - p.end[holder])) if p.has_end[holder] else 0.0
    budget = float(p.energy[holder]) if math.isfinite(p.energy[holder]) else 300.0
    energy = home + frac * budget  # always enough to get home: every path can be made feasible
    ev = live.report(aid, tuple(pos), energy)
    assert ev.outcome.converged
    assert component_problems(scn.problem, ev.outcome, live.reports) == []
    session = live.sim.sessions[holder]
    done = scn.task_index[tasks[0]]
    assert all(s.state.z[done] == holder and s.state.y[done] >= DONE_BID for s in live.sim.sessions)
    assert session.state.path[0] == done  # behind the robot, first
    for t in tasks[1:]:  # still executing, or failed for lack of energy: never back to this robot
        j = scn.task_index[t]
        assert (j in session.locked and ev.after[t] == aid) or (j in session.excluded and ev.after[t] != aid)
    # the reports go on into a child mission, judged from there too
    ev = live.apply([Task("late", tuple(float(x) for x in pos + 3.0), 40.0)], [])
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome, live.reports) == []
    assert live.sim.sessions[holder].reported == (tuple(float(x) for x in pos), energy)


def test_a_report_of_less_energy_cuts_the_path_at_the_first_task_that_no_longer_fits():
    scn = generate("uniform", 2, 8, seed=5)
    live = LiveSimulation(scn, "H2", SimConfig(seed=5))
    holder = max(range(2), key=lambda i: len(live.outcome.paths[i]))
    path = list(live.outcome.paths[holder])
    assert len(path) >= 3
    aid, ids = scn.agent_ids[holder], scn.task_ids
    first = ids[path[0]]
    live.progress("started", aid, first)
    live.progress("done", aid, first)
    pos = scn.tasks[path[0]].position
    # just enough for the next task and home: everything after it goes to the other agent or none
    nxt, home = np.array(scn.tasks[path[1]].position), scn.problem.end[holder]
    need = float(scn.problem.epd[holder] * (np.linalg.norm(nxt - pos) + np.linalg.norm(home - nxt)))
    session = live.sim.sessions[holder]
    assert report_position(session, pos, need * 1.0001, 0.0) is None
    assert list(session.state.path) == path[:2] and session.state.needs_build
    assert all(session.state.z[j] == NONE and session.state.y[j] == 0.0 for j in path[2:])  # released
    ev = live.report(aid, pos, need * 1.0001)  # the same report, then rounds to convergence
    assert component_problems(scn.problem, ev.outcome, live.reports) == []
    ev = live.report(aid, pos, 1e6)  # plenty again: the agent may bid on more
    assert len(live.sim.sessions[holder].state.path) >= 2
    assert component_problems(scn.problem, ev.outcome, live.reports) == []


def test_an_executing_task_out_of_reach_is_failed_and_a_done_one_stays():
    scn = generate("depot", 2, 8, seed=7)
    live = LiveSimulation(scn, "H2", SimConfig(seed=7))
    holder = max(range(2), key=lambda i: len(live.outcome.paths[i]))
    path = list(live.outcome.paths[holder])
    assert len(path) >= 2
    aid = scn.agent_ids[holder]
    tasks = _executing(live, holder, 2)
    pos = scn.tasks[path[0]].position
    ev = live.report(aid, pos, 0.0)  # nothing left: not even the way home
    session = live.sim.sessions[holder]
    assert list(session.state.path) == [path[0]] and session.done == {path[0]}
    assert path[1] in session.excluded and ev.after[tasks[1]] != aid
    bad = component_problems(scn.problem, ev.outcome, live.reports)
    assert bad and all(f"agent {holder}: energy" in b for b in bad)  # honest: it cannot get home


def test_bad_reports_are_refused_and_change_nothing():
    scn = generate("uniform", 2, 5, seed=1)
    live = LiveSimulation(scn, "H2", SimConfig(seed=1))
    before = live.sim.sessions[0].state
    with pytest.raises(ValueError, match="position: 3 coordinates, the mission is 2-D"):
        live.report("a0", (1.0, 2.0, 3.0), 10.0)
    with pytest.raises(ValueError, match="energy: must be a number >= 0"):
        live.report("a0", (1.0, 2.0), -1.0)
    with pytest.raises(ValueError, match="position: coordinates must be finite"):
        live.report("a0", (math.nan, 2.0), 1.0)
    assert live.sim.sessions[0].state is before and live.sim.sessions[0].reported is None
