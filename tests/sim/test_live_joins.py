"""Newcomers join a live mission (docs/live.md, "Agents join"), in process with the daemons' own
rules (``session/joins.py``, ``session/carry.py``): every agent carries its state by agent and
task id, the newcomer bids afresh and takes tasks where it bids best, locks and finished tasks
stay where they are, and the joined mission does not depend on the order newcomers are heard in.
Judged independently (``sim/check.py``): agreement, conflict-free, feasible, score recomputed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import DONE_BID, LOCK_BID, NONE, AgentState
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Agent
from aicbba_daemon.session.joins import join_agents, remap_agents
from aicbba_daemon.sim.check import component_problems
from aicbba_daemon.sim.live import LiveSimulation
from aicbba_daemon.sim.simulator import SimConfig


def test_joined_agents_follow_the_base_sorted_by_id_whatever_the_order_heard():
    base = [{"id": "a0", "start": [0, 0]}, {"id": "a1", "start": [1, 1]}]
    r2, r1 = {"id": "r2", "start": [5, 5]}, {"id": "r1", "start": [9, 9]}
    one, ids1 = join_agents(*join_agents(base, (), r2), r1)
    two, ids2 = join_agents(*join_agents(base, (), r1), r2)
    assert one == two == [*base, r1, r2] and ids1 == ids2 == ("r1", "r2")
    again, ids = join_agents(one, ids1, {"id": "r1", "start": [3, 3]})  # a newer description replaces
    assert again[2] == {"id": "r1", "start": [3, 3]} and ids == ids1
    with pytest.raises(ValueError, match="description.id: 'a1' is already an agent"):
        join_agents(one, ids1, {"id": "a1", "start": [0, 0]})


def test_remap_agents_moves_winners_and_stamps_with_their_agents():
    st_ = AgentState(
        index=1,
        y=np.array([5.0, 3.0, 2.0, DONE_BID]),
        z=np.array([0, 1, NONE, 2], dtype=np.int32),
        s=np.array([10, 20, 30], dtype=np.int64),
    )
    out = remap_agents(st_, ["a0", "r2", "gone"], ["a0", "r1", "r2"])
    assert out.index == 2
    assert out.z.tolist() == [0, 2, NONE, NONE] and out.y.tolist() == [5.0, 3.0, 0.0, 0.0]
    assert out.s.tolist() == [10, 0, 20]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    family=st.sampled_from(["uniform", "clustered", "depot", "tight"]),
    n=st.integers(2, 4),
    m=st.integers(4, 14),
    seed=st.integers(0, 10_000),
    policy=st.sampled_from(("keep", "last:1", "full")),
)
def test_a_newcomer_joins_and_every_invariant_holds(family, n, m, seed, policy):
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, "H1", SimConfig(seed=seed), policy=policy)
    holder = next((i for i, p in enumerate(live.outcome.paths) if len(p) >= 2), None)
    rng = np.random.default_rng(seed)
    locked = done = None
    if holder is not None:
        aid, path = scn.agent_ids[holder], live.outcome.paths[holder]
        done, locked = scn.task_ids[path[0]], scn.task_ids[path[1]]
        live.progress("started", aid, done)
        live.progress("done", aid, done)
        live.progress("started", aid, locked)
    new = Agent("r0", start=tuple(float(x) for x in rng.uniform(0, 100, 2)), energy=float(rng.uniform(50, 400)))
    ev = live.join(new)
    assert ev.scenario.agent_ids[-1] == "r0" and ev.scenario.agent_ids[:-1] == scn.agent_ids
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
    if holder is not None:
        j, k = ev.scenario.task_index[done], ev.scenario.task_index[locked]
        assert all(s.state.z[j] == holder and s.state.y[j] >= DONE_BID for s in live.sim.sessions)
        assert all(s.state.z[k] == holder and s.state.y[k] >= LOCK_BID for s in live.sim.sessions)
    # task events after the join carry the newcomer like everyone else
    ev = live.apply([], [t for t in ev.scenario.task_ids if t not in (done, locked)][:1])
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []


def test_a_newcomer_takes_the_tasks_where_it_bids_best():
    scn = generate("uniform", 3, 12, seed=8)
    live = LiveSimulation(scn, "H1", SimConfig(seed=8))
    held = [(i, j) for i, p in enumerate(live.outcome.paths) for j in p]
    i, j = held[0]
    task = scn.tasks[j]
    ev = live.join(Agent("r0", start=task.position, energy=1e6))  # on the task, with all it needs
    assert ev.after[task.id] == "r0" and ev.before[task.id] == scn.agent_ids[i]
    assert ev.outcome.converged and component_problems(ev.scenario.problem, ev.outcome) == []
    second = live.join(Agent("q0", start=(0.0, 0.0), energy=1e6))  # sorts before r0: indices move
    assert second.scenario.agent_ids[-2:] == ("q0", "r0") and second.after[task.id] == "r0"
    assert second.outcome.converged and component_problems(second.scenario.problem, second.outcome) == []
