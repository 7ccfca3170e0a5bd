"""A replan policy's kept tasks (``AgentState.kept``) are not auctioned again: the H2 rival rule
releases none of them, and the tasks held when a live mission began (``AgentState.guard``)
change hands only for a bid better by the replan margin (``core/bundle.py``, docs/live.md)."""

from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.bundle import NONE, REPLAN_MARGIN, Planner, greedy_cut
from aicbba_daemon.core.cbba import CbbaEngine
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import Scenario, Task
from aicbba_daemon.session.carry import carry


def solo_converged(scn: Scenario, i: int = 0):
    eng = CbbaEngine(scn.problem, i, "H2")
    state, _ = eng.step(eng.initial_state(), [], 1)
    return state


@settings(max_examples=60, deadline=None)
@given(family=st.sampled_from(FAMILIES), seed=st.integers(0, 10_000), m=st.integers(3, 12))
def test_a_new_task_never_releases_a_kept_one(family, seed, m):
    scn = generate(family, 1, m, seed=seed)
    parent = solo_converged(scn)
    rng = np.random.default_rng(seed)
    new = Task(id="new", position=tuple(float(x) for x in rng.uniform(0, 100, 2)), reward=float(rng.uniform(50, 100)))
    child = replace(scn, tasks=(*scn.tasks, new), _index={})
    old_ids, new_ids = [t.id for t in scn.tasks], [t.id for t in child.tasks]
    carried = carry(parent, old_ids, new_ids, "keep")
    assert carried.kept == len(parent.bundle)
    eng = CbbaEngine(child.problem, 0, "H2")
    after, _ = eng.step(carried, [], 2)
    loose, _ = CbbaEngine(child.problem, 0, "H2").step(replace(carried, kept=0, guard=None), [], 2)
    assert set(carried.bundle) <= set(after.bundle)  # every kept task stays
    assert len(set(carried.bundle) & set(after.bundle)) >= len(set(carried.bundle) & set(loose.bundle))
    replay = Planner(child.problem, 0)
    assert greedy_cut(
        replay, "H2", after.y.copy(), after.z.copy(), list(carried.bundle), kept=len(carried.bundle)
    ) == len(carried.bundle)


def test_a_kept_task_yields_only_when_a_margin_is_asked_for():
    """One agent holds t0 (reward 10); t1 (reward 100) lies the other way, and the budget (25)
    takes one of them: the replay keeps t0 when it is kept, and cuts it when it is not, or when
    a margin the rival beats is asked for."""
    agent = replace(generate("uniform", 1, 1, seed=0).agents[0], start=(0.0, 0.0), end=None, energy=25.0)
    tasks = (Task(id="t0", position=(10.0, 0.0), reward=10.0), Task(id="t1", position=(-10.0, 0.0), reward=100.0))
    p = Scenario(name="k", agents=(agent,), tasks=tasks).problem
    y, z = np.zeros(2), np.full(2, NONE, dtype=np.int32)
    y[0], z[0] = 10.0, 0
    cuts = {
        (kept, margin): greedy_cut(Planner(p, 0), "H2", y.copy(), z.copy(), [0], kept=kept, margin=margin)
        for kept, margin in ((1, None), (0, None), (1, 0.2), (1, 20.0))
    }
    assert cuts == {(1, None): 1, (0, None): 0, (1, 0.2): 0, (1, 20.0): 1}


def test_a_guarded_task_changes_hands_only_for_the_margin():
    scn = generate("uniform", 2, 6, seed=5)
    eng = CbbaEngine(scn.problem, 1, "H1")
    st0 = eng.initial_state()
    mine, _ = eng.step(st0, [], 1)
    assert mine.bundle
    j = mine.bundle[0]
    bid = float(mine.y[j])
    for held_bid, guard, wins in [
        (bid / (1 + REPLAN_MARGIN) * 1.01, True, False),  # better, but not by the margin
        (bid / (1 + REPLAN_MARGIN) * 0.99, True, True),  # better by more than the margin
        (bid * 0.999, False, True),  # unguarded: any better bid wins
    ]:
        y, z = np.zeros(scn.n_tasks), np.full(scn.n_tasks, NONE, dtype=np.int32)
        y[j], z[j] = held_bid, 0
        other = replace(st0, y=y, z=z, guard=(z != NONE) if guard else None)
        out, _ = eng.step(other, [], 2)
        assert (j in out.bundle) == wins, (held_bid, guard)
