"""The H2 engine's rival check skips its replay when the same bundle found no rival before and no
task got easier to win since (``CbbaEngine._release_behind_rivals``): on random scenarios and
random message orders (and random kept prefixes and guards, as a live mission's carry sets them,
and random freed tasks, as a departure sets them) the skipped calls decide what a fresh replay
decides."""

from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.bundle import Planner, greedy_cut, guarded, win_threshold
from aicbba_daemon.core.cbba import CbbaEngine
from aicbba_daemon.core.generate import FAMILIES, generate


def fresh_cut(engine: CbbaEngine, y, z, bundle: list[int], cut: int, kept: int, guard, freed) -> int:
    replay = Planner(engine.problem, engine.index, engine._allowed, engine._fixed)
    replay.set_path(list(engine.base_path))
    threshold = guarded(win_threshold(engine.index, y, z, engine.problem.n_agents), engine.index, z, guard)
    threshold[bundle[:cut]] = np.inf
    return greedy_cut(replay, engine.heuristic, y, z, bundle[:cut], threshold, kept, freed=freed)


def run_checked(family: str, seed: int, n: int, m: int, order_seed: int) -> dict[str, int]:
    """Random asynchronous steps of n H2 agents, each rival check compared with a fresh replay."""
    scn = generate(family, n, m, seed=seed)
    problem = scn.problem
    engines = [CbbaEngine(problem, i, "H2") for i in range(n)]
    calls = {"all": 0, "skipped": 0}
    for eng in engines:
        original = eng._release_behind_rivals

        def checked(y, z, bundle, cut, kept=0, guard=None, freed=None, eng=eng, original=original):
            want = fresh_cut(eng, y.copy(), z.copy(), bundle, cut, kept, guard, freed)
            before = eng._no_rival
            got = original(y, z, bundle, cut, kept, guard, freed)
            calls["all"] += 1
            calls["skipped"] += before is not None and got == cut and eng._no_rival is before
            assert got == want
            return got

        eng._release_behind_rivals = checked
    rng = np.random.default_rng(order_seed)
    states = [e.initial_state() for e in engines]
    msgs = [e.message(s) for e, s in zip(engines, states)]
    for t in range(1, 12 * n):
        i = int(rng.integers(n))
        inbox = [msgs[k] for k in rng.permutation(n) if k != i and rng.random() < 0.7]
        if rng.random() < 0.2:  # as a replan policy's carry: the first tasks are kept
            kept = int(rng.integers(len(states[i].bundle) + 1))
            states[i] = replace(states[i], kept=kept, guard=rng.random(m) < 0.5)
        if rng.random() < 0.1:  # as a departure: tasks it freed compete with kept ones
            states[i] = replace(states[i], freed=rng.random(m) < 0.3)
        states[i], msgs[i] = engines[i].step(states[i], inbox, t)
    return calls


@settings(max_examples=40, deadline=None)
@given(
    family=st.sampled_from(FAMILIES),
    seed=st.integers(0, 10_000),
    n=st.integers(2, 5),
    m=st.integers(3, 16),
    order_seed=st.integers(0, 10_000),
)
def test_skipped_replays_decide_as_a_fresh_replay(family, seed, n, m, order_seed):
    assert run_checked(family, seed, n, m, order_seed)["all"] > 0


def test_the_replay_is_skipped_often():
    calls = [run_checked("uniform", seed, 4, 12, seed) for seed in range(10)]
    assert sum(c["skipped"] for c in calls) > 0.1 * sum(c["all"] for c in calls)
