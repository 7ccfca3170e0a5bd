"""Tests of the Prim's-MST allocation baseline (aicbba_daemon.algorithms.prim)."""

from __future__ import annotations

import pytest

from aicbba_daemon.algorithms.exact import solve_exact
from aicbba_daemon.algorithms.prim import solve_prim
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import Scenario
from aicbba_daemon.core.scoring import evaluate
from aicbba_daemon.core.validate import loads_scenario, scenario_from_dict


def make(agents: list[dict], tasks: list[tuple]) -> Scenario:
    """A scenario from agent documents and (x, y, reward[, requires]) task tuples."""
    docs = [{"id": f"a{i}", **a} for i, a in enumerate(agents)]
    tdocs = [
        {"id": f"t{j}", "position": [t[0], t[1]], "reward": t[2], **({"requires": t[3]} if len(t) > 3 else {})}
        for j, t in enumerate(tasks)
    ]
    return scenario_from_dict({"version": 1, "name": "hand", "agents": docs, "tasks": tdocs})


def test_route_is_preorder_with_children_by_edge_cost():
    """One robot: the tree is root->A(1), root->B(1.2), A->C(1.5); the route is the preorder A, C, B.

    Joining order is A, B, C (by edge cost), and index order would visit B (t1) before A (t2):
    only a depth-first preorder with children sorted by edge cost gives [t2, t0, t1].
    """
    scn = make([{"start": [0, 0]}], [(2.5, 0, 1), (0, 1.2, 1), (1, 0, 1)])  # C, B, A
    assert solve_prim(scn) == [[2, 0, 1]]


def test_globally_cheapest_edge_wins_with_ties_to_lower_agent():
    """Two robots on a line: ties go to robot 0, then robot 0's tree (now at 4) is cheapest to 6.

    r0 at 0, r1 at 10; tasks at 1, 9, 4, 6. Rounds: r0-t0 (1, tie with r1-t1 -> lower agent), r1-t1 (1),
    r0:t0-t2 (3, tie with r1:t1-t3 -> lower agent), r0:t2-t3 (2 < 3).
    """
    scn = make([{"start": [0, 0]}, {"start": [10, 0]}], [(1, 0, 1), (9, 0, 1), (4, 0, 1), (6, 0, 1)])
    assert solve_prim(scn) == [[0, 2, 3], [1]]


def test_energy_budget_excludes_a_connection():
    """With energy 4, robot 0 can reach t2 (route 4, on the boundary) but not t3 (route 6): t3 goes to robot 1."""
    agents = [{"start": [0, 0], "energy": 4.0}, {"start": [10, 0]}]
    scn = make(agents, [(1, 0, 1), (9, 0, 1), (4, 0, 1), (6, 0, 1)])
    assert solve_prim(scn) == [[0, 2], [1, 3]]


def test_end_point_counts_in_the_budget():
    """The return leg to ``end`` is part of the route: a round trip of 8 > 7 is refused, 6 <= 7 accepted."""
    scn = make([{"start": [0, 0], "end": [0, 0], "energy": 7.0}], [(3, 0, 1), (4, 0, 1)])
    assert solve_prim(scn) == [[0]]


def test_capacity_and_capability():
    """Capacity stops a tree from growing; a task needing 'lift' goes only to the robot that has it."""
    agents = [
        {"start": [0, 0], "capacity": 1, "capabilities": ["survey"]},
        {"start": [50, 0], "capabilities": ["survey", "lift"]},
    ]
    scn = make(agents, [(1, 0, 1), (2, 0, 1), (3, 0, 1, "lift")])
    paths = solve_prim(scn)
    assert paths[0] == [0]
    assert sorted(paths[1]) == [1, 2]


def test_ignores_rewards():
    """Prim allocates a task even when its reward is far below the energy it costs (a baseline trait)."""
    scn = make([{"start": [0, 0]}], [(40, 0, 0.0)])
    paths = solve_prim(scn)
    assert paths == [[0]]
    assert evaluate(scn.problem, paths).score == pytest.approx(-40.0)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("family", FAMILIES)
def test_feasible_and_conflict_free_on_every_family(family, dim):
    """On every family Prim's routes are feasible and no task is held twice."""
    for seed in range(3):
        scn = generate(family, 5, 30, seed, dim=dim)
        ev = evaluate(scn.problem, solve_prim(scn))
        assert ev.feasible and ev.conflicts == 0, ev.problems


def test_loose_allocates_every_task():
    """Without limits every task can be allocated, so Prim allocates every task."""
    scn = generate("loose", 4, 40, seed=9)
    assert evaluate(scn.problem, solve_prim(scn)).tasks_assigned == 40


def test_no_tasks():
    """Without tasks every robot gets an empty route."""
    assert solve_prim(generate("depot", 3, 0, seed=0)) == [[], [], []]


def test_deterministic():
    """Same scenario (also after a JSON round trip) gives the same routes."""
    scn = generate("hetero", 6, 40, seed=4)
    assert solve_prim(scn) == solve_prim(scn) == solve_prim(loads_scenario(scn.dumps()))


@pytest.mark.parametrize("family", FAMILIES)
def test_never_beats_the_optimum(family):
    """Prim's score never exceeds the exact optimum (a cross-check of both solvers)."""
    for seed in range(3):
        scn = generate(family, 3, 8, seed)
        prim = evaluate(scn.problem, solve_prim(scn)).score
        assert prim <= evaluate(scn.problem, solve_exact(scn)).score + 1e-9
