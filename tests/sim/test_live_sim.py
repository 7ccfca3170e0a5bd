"""Live missions in process: task events on a converged swarm, every session carried into the
child mission by the replan policy (``session/carry.py``, the daemons' own code), then run to
convergence. Invariants on random scenarios and event streams: conflict-free agreement, feasible
paths, recomputed score equal to the reported one, a retired task never back, the same seed the
same result; and what each policy keeps."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import NONE
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Task
from aicbba_daemon.session.carry import carry, child_tasks, kept_bundle
from aicbba_daemon.sim.check import component_problems
from aicbba_daemon.sim.live import LiveSimulation, child_scenario
from aicbba_daemon.sim.simulator import SimConfig

POLICIES = ("keep", "last:1", "full")


def _events(seed: int, scn_tasks: list[str], k: int) -> list[tuple[list[Task], list[str]]]:
    """``k`` seeded events: each adds 1-2 tasks at random places and cancels 0-1 existing ones."""
    rng = np.random.default_rng(seed)
    alive, out, fresh = list(scn_tasks), [], 0
    for _ in range(k):
        add = []
        for _ in range(int(rng.integers(1, 3))):
            add.append(Task(f"n{fresh}", tuple(float(x) for x in rng.uniform(0, 100, 2)), float(rng.uniform(5, 60))))
            fresh += 1
        cancel = [alive[int(rng.integers(len(alive)))]] if alive and rng.random() < 0.6 else []
        alive = [t for t in alive if t not in cancel] + [t.id for t in add]
        out.append((add, cancel))
    return out


def _run(family: str, n: int, m: int, seed: int, policy: str, k: int = 3) -> LiveSimulation:
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, "H2", SimConfig(seed=seed), policy=policy)
    for add, cancel in _events(seed, list(scn.task_ids), k):
        live.apply(add, cancel)
    return live


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    family=st.sampled_from(["uniform", "clustered", "depot", "tight"]),
    n=st.integers(2, 5),
    m=st.integers(3, 14),
    seed=st.integers(0, 10_000),
    policy=st.sampled_from(POLICIES),
)
def test_every_event_converges_conflict_free_and_feasible(family, n, m, seed, policy):
    live = _run(family, n, m, seed, policy)
    retired: set[str] = set()
    for ev in live.events:
        out, scn = ev.outcome, ev.scenario
        assert out.converged, f"event did not converge ({out.rounds} rounds)"
        assert component_problems(scn.problem, out) == []  # agreement, conflict-free, feasible, score
        retired |= set(ev.before) - set(ev.after)
        assert not retired & set(scn.task_ids)  # a retired task never comes back
        held = [t for t, o in ev.after.items() if o is not None]
        assert len(held) == len(set(held))


@pytest.mark.parametrize("policy", POLICIES)
def test_the_same_seed_gives_the_same_live_mission(policy):
    a, b = _run("uniform", 4, 12, 7, policy), _run("uniform", 4, 12, 7, policy)
    assert [e.after for e in a.events] == [e.after for e in b.events]
    assert [e.outcome.rounds for e in a.events] == [e.outcome.rounds for e in b.events]


def test_keep_carries_the_bundle_and_full_starts_afresh():
    scn = generate("uniform", 3, 10, seed=4)
    live = LiveSimulation(scn, "H2", SimConfig(seed=4))
    st0 = next(s for s in live.sim.states if len(s.bundle) >= 2)
    old, drop = list(scn.task_ids), scn.task_ids[st0.bundle[0]]
    new = child_tasks(old, [drop], ["x1"])
    assert new == [t for t in old if t != drop] + ["x1"]
    kept = carry(st0, old, new, "keep")
    assert [new[j] for j in kept.bundle] == [old[j] for j in st0.bundle[1:]]
    assert [new[j] for j in kept.path] == [old[j] for j in st0.path if old[j] != drop]
    assert kept.z[new.index("x1")] == NONE and kept.y[new.index("x1")] == 0.0
    for t in new[:-1]:  # every task that stayed keeps its winner and bid in the carried view
        assert kept.z[new.index(t)] == st0.z[old.index(t)] and kept.y[new.index(t)] == st0.y[old.index(t)]
    assert kept.needs_build and np.array_equal(kept.s, st0.s)
    last = carry(st0, old, new, "last:1")
    assert [new[j] for j in last.bundle] == [old[j] for j in st0.bundle[1:-1]]
    released = old[st0.bundle[-1]]
    assert last.z[new.index(released)] == NONE  # released in its own view, auctioned again
    full = carry(st0, old, new, "full")
    assert full.bundle == () and full.path == () and np.all(full.z == NONE) and np.all(full.y == 0)
    assert kept_bundle((3, 1, 2), "last:5") == () and kept_bundle((3, 1, 2), "keep") == (3, 1, 2)


def test_child_scenarios_refuse_unknown_cancels_and_reused_ids():
    scn = generate("uniform", 2, 4, seed=1)
    with pytest.raises(ValueError, match="unknown"):
        child_scenario(scn, cancel=["nope"])
    with pytest.raises(ValueError, match="already"):
        child_scenario(scn, add=[Task(scn.task_ids[0], (1.0, 1.0), 1.0)])
    live = LiveSimulation(scn, "H2")
    live.apply(cancel=[scn.task_ids[1]])
    with pytest.raises(ValueError, match="retired"):
        live.apply(add=[Task(scn.task_ids[1], (1.0, 1.0), 1.0)])


def test_under_keep_an_unprofitable_new_task_moves_no_other_task():
    """A task nobody gains from (reward 0 far away) leaves every other owner as it was: the
    carried views are already agreed, and nothing is re-auctioned under ``keep``."""
    scn = generate("uniform", 4, 12, seed=3)
    live = LiveSimulation(scn, "H2", SimConfig(seed=3), policy="keep")
    ev = live.apply(add=[Task("far", (99.0, 99.0), 0.0)])
    assert ev.outcome.converged and ev.churn == []
    assert {t: o for t, o in ev.after.items() if t != "far"} == ev.before


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 5), m=st.integers(4, 14), seed=st.integers(0, 10_000), policy=st.sampled_from(POLICIES))
def test_a_started_task_never_moves_and_a_failed_one_goes_to_another_agent(n, m, seed, policy):
    """Locks (``session/progress.py``): a started task stays with its agent, first in its path,
    through task events under every policy; once failed it is auctioned again and never goes back
    to the agent that failed it; every outcome converges conflict-free and feasible."""
    scn = generate("uniform", n, m, seed=seed)
    live = LiveSimulation(scn, "H2", SimConfig(seed=seed), policy=policy)
    holder = next((i for i, p in enumerate(live.outcome.paths) if p), None)
    if holder is None:
        return
    aid = scn.agent_ids[holder]
    task = scn.task_ids[live.outcome.paths[holder][-1]]  # its last task: starting it reorders the path
    ev = live.progress("started", aid, task)
    assert ev.after[task] == aid and component_problems(ev.scenario.problem, ev.outcome) == []
    assert live.sim.sessions[holder].state.path[0] == live.scn.task_index[task]
    for add, cancel in _events(seed, [t for t in live.scn.task_ids if t != task], 2):
        ev = live.apply(add, cancel)
        assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
        assert ev.after[task] == aid  # executing: never moved while its agent is live
        j = live.scn.task_index[task]
        assert all(s.state.z[j] == holder for s in live.sim.sessions)
    ev = live.progress("failed", aid, task)
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
    assert ev.after[task] != aid  # auctioned again, never back to the agent that failed it
    with pytest.raises(ValueError, match="not in the agent's plan"):
        live.progress("started", aid, task)


def test_a_stalled_agent_gives_up_its_locks_with_its_other_claims():
    """An agent that finds it was silent past the others' timeout knows they released it, its
    executing task too (taken over): it drops the lock with its claims and bids afresh."""
    from aicbba_daemon.session.progress import start_task

    scn = generate("uniform", 3, 9, seed=2)
    live = LiveSimulation(scn, "H2", SimConfig(seed=2))
    i = next(k for k, p in enumerate(live.outcome.paths) if p)
    session = live.sim.sessions[i]
    j = session.state.path[0]
    assert start_task(session, j, 0.0) is None and session.locked == {j}
    session.stall(1.0)
    assert session.locked == set() and j not in session.state.path and session.state.z[j] != i
    assert session.engine.base_path == ()


def test_of_two_robots_executing_one_task_the_later_lock_wins_and_the_zombie_lets_go():
    """A returning zombie's agent still holds a lock on a task that another robot took over and
    started later: the later lock's claim is higher, the zombie's agent loses the task (out of
    its path and its locks) at its next step, and the views agree on the later robot."""
    from aicbba_daemon.session.progress import start_task

    scn = generate("uniform", 2, 6, seed=4)
    live = LiveSimulation(scn, "H2", SimConfig(seed=4))
    zombie, other = live.sim.sessions
    j = next(t for t in range(scn.n_tasks) if t in zombie.state.path or t in other.state.path)
    for s, stamp in ((zombie, 100.0), (other, 200.0)):
        if j not in s.state.path:  # the task in this agent's plan too (as after a takeover)
            s.state = replace(s.state, path=(j, *s.state.path))
        assert start_task(s, j, 0.0, stamp_s=stamp) is None
    assert zombie.state.y[j] < other.state.y[j]
    zombie.step([other.message()], 10**6, 1.0)
    assert zombie.state.z[j] == 1 and j not in zombie.locked and j not in zombie.state.path
    assert other.locked == {j} and other.state.path[0] == j


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 5), m=st.integers(4, 14), seed=st.integers(0, 10_000), policy=st.sampled_from(POLICIES))
def test_a_done_task_is_never_auctioned_again_not_even_after_its_agent_departs(n, m, seed, policy):
    """``done`` (after ``started``): the task stays its agent's in every view through task events
    under every policy, and when the others release that agent (it departed) the finished task is
    not freed: never resurrected. Its agent cannot fail or start it again."""
    from aicbba_daemon.core.cbba import DONE_BID

    scn = generate("uniform", n, m, seed=seed)
    live = LiveSimulation(scn, "H2", SimConfig(seed=seed), policy=policy)
    holder = next((i for i, p in enumerate(live.outcome.paths) if p), None)
    if holder is None:
        return
    aid = scn.agent_ids[holder]
    task = scn.task_ids[live.outcome.paths[holder][0]]
    with pytest.raises(ValueError, match="not executing"):
        live.progress("done", aid, task)
    live.progress("started", aid, task)
    ev = live.progress("done", aid, task)
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
    for add, cancel in _events(seed, [t for t in live.scn.task_ids if t != task], 2):
        ev = live.apply(add, cancel)
        assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
        j = live.scn.task_index[task]
        assert all(s.state.z[j] == holder and s.state.y[j] >= DONE_BID for s in live.sim.sessions)
    for k, s in enumerate(live.sim.sessions):
        if k != holder:
            s.release(holder, 0.0)
            assert s.state.z[j] == holder  # released agent, finished task: still finished
    for event in ("failed", "started"):
        with pytest.raises(ValueError, match="not in the agent's plan"):
            live.progress(event, aid, task)


def test_a_departed_agents_executing_task_is_released_only_after_the_takeover_delay():
    """With a takeover delay (the daemons: one heartbeat timeout), an agent that departs loses its
    other tasks at once and its executing one only when the delay ran out, even while a
    neighbour's stale view relays it; the swarm then gives the task to another agent."""
    from aicbba_daemon.core.cbba import LOCK_BID

    scn = generate("uniform", 3, 9, seed=2)
    live = LiveSimulation(scn, "H2", SimConfig(seed=2))
    holder = max(range(3), key=lambda i: len(live.outcome.paths[i]))
    path = list(live.outcome.paths[holder])
    assert len(path) >= 2
    j = path[0]
    ev = live.progress("started", scn.agent_ids[holder], scn.task_ids[j])
    others = [s for k, s in enumerate(live.sim.sessions) if k != holder]
    stale = others[1].message()  # a view from before the departure, relayed late
    for s in others:
        s.timing = replace(s.timing, takeover_s=2.0)
        s.release(holder, 10.0)
        assert s.state.z[j] == holder and s.state.y[j] >= LOCK_BID  # executing: still its own
        assert all(s.state.z[t] != holder for t in path[1:])  # the rest freed at once
    a = others[0]
    a.step([stale], 10**6, 11.0)
    assert a.state.z[j] == holder and all(a.state.z[t] != holder for t in path[1:])
    assert a.take_over(11.9) == [] and a.state.z[j] == holder
    assert a.take_over(12.0) == [holder] and a.state.z[j] != holder
    a.step([], 10**6 + 1, 12.0)
    assert a.state.z[j] != holder  # auctioned again, not to the departed agent
    assert ev.outcome.converged


def test_a_done_task_cannot_be_cancelled():
    """Its reward is banked: cancelling it would take the reward back; the event is refused, in
    process and in the daemons' task events alike."""
    from aicbba_daemon.daemon.tasks import TaskError, child_mission
    from aicbba_daemon.transport.wire import Mission

    scn = generate("uniform", 3, 9, seed=2)
    live = LiveSimulation(scn, "H1", SimConfig(seed=2))
    i = next(k for k, p in enumerate(live.outcome.paths) if p)
    tid = scn.task_ids[live.outcome.paths[i][0]]
    live.progress("started", scn.agent_ids[i], tid)
    live.progress("done", scn.agent_ids[i], tid)
    with pytest.raises(ValueError, match=f"cancel: task '{tid}' is done"):
        live.apply([], [tid])
    with pytest.raises(TaskError, match=f"id: task '{tid}' is done"):
        child_mission(Mission(mission_id="m", scenario=scn.to_json()), cancel=[tid], done={tid})
