"""Robots drive their plans while tasks arrive, in simulated time (``sim/drive.py``): every
step converges conflict-free and feasible from the robots' reports, each task is done once and
its reward banked, waits run from arrival to completion, a cancelled task is never done, the
same seed drives the same way."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Task
from aicbba_daemon.experiments.live import stream
from aicbba_daemon.sim.drive import drive
from aicbba_daemon.sim.live import LiveSimulation
from aicbba_daemon.sim.simulator import SimConfig


def _run(family: str, n: int, m: int, seed: int, policy: str, events: int = 4, speed: float = 8.0):
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, "H1", SimConfig(seed=seed), policy=policy)
    arrivals = [(1.5 * (k + 1), add, cancel) for k, (add, cancel) in enumerate(stream(seed, scn.task_ids, events))]
    return scn, live, arrivals, drive(live, speed, arrivals)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    family=st.sampled_from(["uniform", "depot", "clustered"]),
    n=st.integers(2, 4),
    m=st.integers(3, 10),
    seed=st.integers(0, 10_000),
    policy=st.sampled_from(("keep", "last:1", "full")),
)
def test_driving_keeps_every_invariant_and_banks_each_done_task_once(family, n, m, seed, policy):
    scn, live, arrivals, out = _run(family, n, m, seed, policy)
    assert out.ok, out.problems
    rewards = {t.id: t.reward for t in live.scn.tasks}
    assert math.isclose(out.banked[-1][1], sum(rewards[t] for t in out.waits))
    assert all(w >= 0 for w in out.waits.values())
    assert [b for _, b in out.banked] == sorted(b for _, b in out.banked)  # banked only grows
    arrived = {t.id: at for at, add, _ in arrivals for t in add}
    for at, _, cancel in arrivals:  # a task cancelled before its robot got there is never done
        for t in cancel:
            assert t not in out.waits or arrived.get(t, 0.0) + out.waits[t] <= at
    assert set(out.waits) | set(out.undone) == set(live.scn.task_ids)
    for s in live.sim.sessions:  # what a robot finished is done in every view
        assert s.done <= {live.scn.task_index[t] for t in out.waits}


def test_the_same_seed_drives_the_same_way():
    a = _run("uniform", 3, 8, 5, "keep")[3]
    b = _run("uniform", 3, 8, 5, "keep")[3]
    assert a.banked == b.banked and a.waits == b.waits and a.messages == b.messages


def test_a_task_arriving_later_waits_from_its_arrival():
    scn = generate("uniform", 2, 3, seed=1)
    live = LiveSimulation(scn, "H1", SimConfig(seed=1))
    late = Task("late", (50.0, 50.0), 40.0)
    out = drive(live, 5.0, [(3.0, [late], [])])
    assert out.ok and "late" in out.waits
    done_at = 3.0 + out.waits["late"]  # it arrived at 3 s: its wait runs from there
    assert any(math.isclose(t, done_at) for t, _ in out.banked) and done_at <= out.t_end
