"""A replan policy's kept tasks (``AgentState.kept``) yield to the H2 rival rule only for a rival
better by the replan margin, and the tasks held when a live mission began (``AgentState.guard``)
change hands only for a bid better by it (``core/bundle.py``, docs/live.md)."""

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
    assert len(set(carried.bundle) & set(after.bundle)) >= len(set(carried.bundle) & set(loose.bundle))
    # with an unbounded margin no rival ever releases a kept task
    replay = Planner(child.problem, 0)
    assert greedy_cut(
        replay, "H2", after.y.copy(), after.z.copy(), list(carried.bundle), kept=len(carried.bundle), margin=np.inf
    ) == len(carried.bundle)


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
