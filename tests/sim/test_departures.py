"""Departures in the in-process simulator (aicbba_daemon.sim.events), and the line-topology stall.

An agent leaves at a round, survivors release it each at its own round, and it may rejoin with a
fresh state. The regression test reproduces issue 8's "two agents of one component never agree"
after killing the middle agent of a line, with a seed.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.generate import generate
from aicbba_daemon.sim.check import component_problems
from aicbba_daemon.sim.events import Departure, Schedule
from aicbba_daemon.sim.simulator import SimConfig, simulate


def test_departed_agent_tasks_go_to_survivors() -> None:
    """Agent 2 of 5 (full graph) leaves at round 3, once it holds tasks; the survivors release it
    at rounds 4..7 and converge without it: it holds nothing, no survivor's view names it as a
    winner, the survivors agree conflict-free and feasibly, and it is reported as departed."""
    scn = generate("uniform", 5, 12, 3)
    before = simulate(scn.problem, "H1", SimConfig(max_rounds=2))
    assert before.states[2].bundle  # it held tasks when it left
    out = simulate(scn.problem, "H1", SimConfig(departures=(Departure(2, 3, release=1, spread=3),), seed=4))
    assert out.converged and out.agree and out.departed == [2]
    assert out.components == [[0, 1, 3, 4]] and out.connected
    assert out.paths[2] == []
    assert all(not (out.states[i].z == 2).any() for i in (0, 1, 3, 4))
    assert component_problems(scn.problem, out) == []


def test_release_rounds_differ_per_survivor_and_are_seeded() -> None:
    """With a spread, survivors release at different rounds within [at+release, at+release+spread];
    the same seed gives the same rounds, another seed other rounds."""
    dep = (Departure(1, 5, release=2, spread=6),)
    a, b, c = Schedule(dep, 8, 1), Schedule(dep, 8, 1), Schedule(dep, 8, 2)
    rounds = [r for r, _, _ in a.releases]
    assert a.releases == b.releases and a.releases != c.releases
    assert sorted(i for _, i, _ in a.releases) == [0, 2, 3, 4, 5, 6, 7]
    assert all(7 <= r <= 13 for r in rounds) and len(set(rounds)) > 1
    assert a.last_event == max(rounds)


def test_departure_arguments_are_checked() -> None:
    """Bad departures are refused with a message naming the field."""
    with pytest.raises(ValueError, match="^departures:"):
        Departure(0, 0)
    with pytest.raises(ValueError, match="^departures: rejoin"):
        Departure(0, 5, release=1, spread=2, rejoin=8)
    with pytest.raises(ValueError, match="^departures: agent 9"):
        Schedule((Departure(9, 2),), 4, 0)
    with pytest.raises(ValueError, match="departs twice"):
        Schedule((Departure(1, 2), Departure(1, 4)), 4, 0)


def test_rejoined_agent_is_heard_and_takes_part_again() -> None:
    """Agent 0 leaves at round 4 and rejoins at round 12 with a fresh state: the run converges with
    all five agents agreeing (it bids again: some task is its own) and nothing is departed."""
    scn = generate("clustered", 5, 12, 7)
    out = simulate(scn.problem, "H1", SimConfig(topology="ring", departures=(Departure(0, 4, spread=2, rejoin=12),)))
    assert out.converged and out.agree and out.departed == []
    assert out.states[0].bundle and out.paths[0]
    assert component_problems(scn.problem, out) == []


def test_killing_the_middle_of_a_line_splits_it_and_each_side_agrees() -> None:
    """A line of 6 loses agent 2: the live graph has components [0, 1] and [3, 4, 5], reported
    disconnected; each component agrees on one conflict-free, feasible view."""
    scn = generate("uniform", 6, 14, 2)
    out = simulate(scn.problem, "H2", SimConfig(topology="line", departures=(Departure(2, 6, spread=2),)))
    assert out.connected is False and out.components == [[0, 1], [3, 4, 5]]
    assert component_problems(scn.problem, out) == []


def test_line_kill_regression_every_component_settles() -> None:
    """Issue 8's stall, reproduced in-process: uniform 10 x 50 (seed 0), line, H1, no faults; agent
    4 (the middle) leaves at round 9 and the others release it at round 10. Both components must
    agree, well before the round cap (1110 rounds here).

    How this was checked: with the published decision table (rows 9, 11, 12 and 13 acting on
    strictly newer news only, i.e. ``core/consensus.py`` before the "equal news" rules) this run
    hits the round cap: agents 2 and 3 hold task 49 as won by 7 and by 0 (equal bids, equal news
    of 7, the sender only newer about 0: row 12 leaves it), and agents 5 and 6 disagree on tasks
    3 and 32 (none against 3's claim, equal news of 3: row 13 leaves it), because the other
    side's stamps no longer rise. Of 72 such seeded runs (seeds 0-11, kills at rounds 2-20) 5
    stalled before the fix and none after.
    """
    scn = generate("uniform", 10, 50, 0)
    out = simulate(scn.problem, "H1", SimConfig(topology="line", departures=(Departure(4, 9, release=1),)))
    assert out.components == [[0, 1, 2, 3], [5, 6, 7, 8, 9]]
    assert out.settled and out.rounds < 200
    assert component_problems(scn.problem, out) == []


def test_link_delays_and_skipping_agreeing_messages_still_converge() -> None:
    """Per-link fixed delays (up to 3 rounds) and daemon-style skipping of agreeing messages slow
    the run down but it still converges conflict-free; the seeded link delays are reproducible."""
    scn = generate("depot", 6, 12, 5)
    plain = simulate(scn.problem, "H3", SimConfig(topology="ring"))
    cfg = SimConfig(topology="ring", link_delay=3, skip_agreeing=True, seed=2)
    a, b = simulate(scn.problem, "H3", cfg), simulate(scn.problem, "H3", cfg)
    assert a.converged and a.conflicts == 0 and component_problems(scn.problem, a) == []
    assert a.rounds > plain.rounds and a.rounds == b.rounds and a.paths == b.paths
    with pytest.raises(ValueError, match="^link_delay:"):
        SimConfig(link_delay=-1)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(3, 7),
    m=st.integers(4, 14),
    topology=st.sampled_from(["full", "ring", "line", "star", "geometric:40"]),
    heuristic=st.sampled_from(["H1", "H2", "H3", "H4"]),
    data=st.data(),
)
def test_random_departures_leave_conflict_free_agreement_among_survivors(
    seed: int, n: int, m: int, topology: str, heuristic: str, data: st.DataObject
) -> None:
    """Random kills (one or two agents, at random rounds, released with a random spread, some
    rejoining) under 30 % drop, per-link delays and daemon-style skipping: every component of survivors ends in one
    conflict-free,
    feasible view, and no survivor's view names a still-departed agent as a winner."""
    scn = generate(data.draw(st.sampled_from(["uniform", "clustered", "tight", "hetero"])), n, m, seed)
    agents = data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=2, unique=True))
    deps = []
    for k in agents:
        at, spread = data.draw(st.integers(1, 12)), data.draw(st.integers(0, 4))
        back = data.draw(st.booleans())
        deps.append(Departure(k, at, release=1, spread=spread, rejoin=at + spread + 3 if back else None))
    cfg = SimConfig(
        topology=topology,
        drop=0.3,
        seed=seed,
        departures=tuple(deps),
        link_delay=data.draw(st.integers(0, 2)),
        skip_agreeing=data.draw(st.booleans()),
    )
    out = simulate(scn.problem, heuristic, cfg)
    assert out.settled
    assert component_problems(scn.problem, out) == []
    gone = np.asarray(out.departed, dtype=np.int32)
    assert all(not np.isin(out.states[i].z, gone).any() for c in out.components for i in c)
