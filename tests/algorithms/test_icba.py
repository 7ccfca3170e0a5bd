"""ICBA: CBBA plus 2-opt routes and release-and-re-auction rounds, never worse than CBBA."""

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.algorithms.icba import removal_impacts, two_opt
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.heuristics import HEURISTICS
from aicbba_daemon.core.scoring import path_length, path_score
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.solve import solve


def square(end):
    """One agent at (0, 0) and tasks on the corners of a 10 x 10 square."""
    agent = {"id": "a", "start": [0, 0]}
    if end:
        agent["end"] = [0, 0]
    tasks = [{"id": f"t{k}", "position": p, "reward": 50} for k, p in enumerate([[0, 10], [10, 10], [10, 0]])]
    return scenario_from_dict({"version": 1, "agents": [agent], "tasks": tasks})


@pytest.mark.parametrize("end", [False, True])
def test_two_opt_finds_the_shortest_order_on_a_square(end):
    """From the crossing order t1, t0, t2 2-opt reaches the optimal tour (brute force over orders)."""
    p = square(end).problem
    best = min(path_length(p, 0, list(o)) for o in itertools.permutations(range(3)))
    assert path_length(p, 0, two_opt(p, 0, [1, 0, 2])) == pytest.approx(best)


def test_removal_impact_is_reward_minus_saved_energy():
    """Each impact is the drop in the path score when that task alone is removed from the tour."""
    p = square(True).problem
    path = [0, 1, 2]
    impacts = removal_impacts(p, 0, path)
    for k, j in enumerate(path):
        assert impacts[k] == pytest.approx(path_score(p, 0, path) - path_score(p, 0, [t for t in path if t != j]))


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(FAMILIES), st.integers(1, 4), st.integers(0, 10), st.integers(0, 999), st.sampled_from(HEURISTICS)
)
def test_icba_is_never_worse_than_cbba(family, n, m, seed, heuristic):
    """ICBA starts from CBBA's allocation and keeps a change only when the team score rises."""
    scn = generate(family, n, m, seed)
    cbba, icba = solve(scn, "cbba", heuristic).to_json(), solve(scn, "icba", heuristic).to_json()
    assert icba["feasible"] and icba["conflicts"] == 0
    assert icba["score"] >= cbba["score"] - 1e-9
