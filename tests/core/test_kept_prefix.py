"""A replan policy's kept tasks (``AgentState.kept``) are not auctioned again: the H2 rival rule
releases none of them, and the tasks held when a live mission began (``AgentState.guard``)
change hands only for a bid better by the replan margin (``core/bundle.py``, docs/live.md)."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.bundle import NONE, REPLAN_MARGIN, Planner, greedy_cut
from aicbba_daemon.core.cbba import LOCK_BID, CbbaEngine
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


@pytest.mark.parametrize("heuristic", ["H1", "H2"])
@pytest.mark.parametrize("policy", ["keep", "last:0", "full"])
def test_a_task_a_departure_freed_is_auctioned_against_kept_ones(heuristic, policy):
    """a0 (budget 25) keeps t0 (reward 20); t1 (reward 100, the other way) is a1's robot's
    executing task, and the budget takes one of them. When a1 departs, t1 is freed: a0 drops its
    kept t0 for it, under every policy and both kinds of bid; without the freed mark (the rule
    off) a kept t0 stays."""
    base = generate("uniform", 1, 1, seed=0).agents[0]
    agents = (
        replace(base, id="a0", start=(0.0, 0.0), end=None, energy=25.0),
        replace(base, id="a1", start=(-60.0, 0.0), end=None, energy=200.0),
    )
    tasks = (Task(id="t0", position=(10.0, 0.0), reward=20.0), Task(id="t1", position=(-10.0, 0.0), reward=100.0))
    scn = Scenario(name="freed", agents=agents, tasks=tasks)
    eng = CbbaEngine(scn.problem, 0, heuristic)
    st0 = eng.initial_state()
    y, z = np.zeros(2), np.full(2, NONE, dtype=np.int32)
    y[1], z[1] = LOCK_BID, 1  # a1's robot executes t1
    held, _ = eng.step(replace(st0, y=y, z=z), [], 1)
    assert held.bundle == (0,)
    carried = carry(held, ["t0", "t1"], ["t0", "t1"], policy)
    carried.y[1], carried.z[1] = LOCK_BID, 1  # a1's lock, as every policy carries it
    eng = CbbaEngine(scn.problem, 0, heuristic)
    child, _ = eng.step(carried, [], 2)
    assert child.bundle == (0,)
    freed = eng.release_agent(child, 1)
    assert freed.freed is not None and freed.freed.tolist() == [False, True]
    after, _ = eng.step(freed, [], 3)
    assert after.bundle == (1,)
    if policy == "keep":  # the rule off: the kept task is not auctioned again
        unmarked, _ = CbbaEngine(scn.problem, 0, heuristic).step(replace(freed, freed=None), [], 3)
        assert unmarked.bundle == (0,)
    again = carry(after, ["t0", "t1"], ["t0", "t1", "t2"], policy)
    if policy == "full":  # a0's claim released by the carry: t1 open, still owed
        assert again.freed is not None and again.freed.tolist() == [False, True, False]
    else:  # kept: not open, no longer marked
        assert again.freed is None


def test_a_departure_marks_only_its_robots_executing_tasks():
    """Static missions stay plain CBBA: a departed agent's claims that are not locks are freed
    unmarked (auctioned where there is room, as any open task)."""
    scn = generate("uniform", 3, 6, seed=2)
    eng = CbbaEngine(scn.problem, 0, "H1")
    st = eng.initial_state()
    st.y[[1, 2, 4]], st.z[[1, 2, 4]] = (5.0, LOCK_BID, 7.0), (1, 1, 2)
    assert eng.release_agent(st, 2).freed is None
    kept_lock = eng.release_agent(st, 1, keep_locks=True)
    assert kept_lock.freed is None and kept_lock.z[2] == 1  # the lock stays a1's for the takeover delay
    assert eng.release_agent(kept_lock, 1).freed.tolist() == [False, False, True, False, False, False]


def test_an_open_freed_task_stays_freed_in_the_child():
    scn = generate("uniform", 2, 4, seed=3)
    eng = CbbaEngine(scn.problem, 0, "H2")
    st = replace(eng.initial_state(), freed=np.array([True, False, True, False]))
    st.z[2], st.y[2] = 1, 5.0  # t2 taken since it was freed
    ids = [t.id for t in scn.tasks]
    child = carry(st, ids, [ids[0], ids[2], ids[3], "new"], "keep")
    assert child.freed is not None and child.freed.tolist() == [True, False, False, False]
