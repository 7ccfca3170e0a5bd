"""Tests of the exact solver (aicbba_daemon.algorithms.exact): hand cases and brute force."""

from __future__ import annotations

import itertools
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.algorithms.exact import solve_exact
from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import Scenario
from aicbba_daemon.core.scoring import evaluate, path_problems, path_score
from aicbba_daemon.core.validate import scenario_from_dict


def make(agents: list[dict], tasks: list[tuple[float, float, float] | tuple[float, float, float, str]]) -> Scenario:
    """A scenario from agent documents and (x, y, reward[, requires]) task tuples."""
    docs = [{"id": f"a{i}", **a} for i, a in enumerate(agents)]
    tdocs = [
        {"id": f"t{j}", "position": [t[0], t[1]], "reward": t[2], **({"requires": t[3]} if len(t) > 3 else {})}
        for j, t in enumerate(tasks)
    ]
    return scenario_from_dict({"version": 1, "name": "hand", "agents": docs, "tasks": tdocs})


def brute_force(scn: Scenario) -> float:
    """The best total score over every assignment of tasks to agents (or none) and every order."""
    p, n, m = scn.problem, scn.n_agents, scn.n_tasks
    best_path: list[dict[frozenset, float]] = []
    for i in range(n):
        table = {}
        for k in range(m + 1):
            for subset in itertools.combinations(range(m), k):
                scores = [
                    path_score(p, i, order)
                    for order in itertools.permutations(subset)
                    if not path_problems(p, i, order)
                ]
                table[frozenset(subset)] = max(scores) if scores else (path_score(p, i, []) if k == 0 else None)
        best_path.append(table)
    best = -float("inf")
    for owner in itertools.product(range(-1, n), repeat=m):
        total = 0.0
        for i in range(n):
            s = best_path[i][frozenset(j for j in range(m) if owner[j] == i)]
            if s is None:
                break
            total += s
        else:
            best = max(best, total)
    return best


def test_hand_two_agents_three_tasks():
    """Two agents on a line, each takes its neighbouring task; the middle one (reward 3, detour 4) stays undone.

    a0 at 0, a1 at 10; t0 at 1 (r 5), t1 at 9 (r 5), t2 at 5 (r 3). Best: a0->t0 (5-1) + a1->t1 (5-1) = 8;
    adding t2 to either costs 4 more for 3 reward, and a0 doing everything scores 13 - 9 = 4.
    """
    scn = make([{"start": [0, 0]}, {"start": [10, 0]}], [(1, 0, 5), (9, 0, 5), (5, 0, 3)])
    paths = solve_exact(scn)
    assert paths == [[0], [1]]
    assert evaluate(scn.problem, paths).score == pytest.approx(8.0)


def test_hand_order_matters():
    """A single agent visits three collinear tasks in the order that minimises the distance, not index order."""
    scn = make([{"start": [0, 0], "end": [0, 0]}], [(3, 0, 20), (1, 0, 20), (2, 0, 20)])
    paths = solve_exact(scn)
    assert paths[0] in ([1, 2, 0], [0, 2, 1])  # out and back along the line: 6 either way
    assert evaluate(scn.problem, paths).score == pytest.approx(60 - 6)


def test_capacity_respected():
    """With capacity 1 the agent takes only the better of two tasks (t0: 10-3 beats t1: 10-4)."""
    agents = [{"start": [0, 0], "capacity": 1}, {"start": [20, 0], "energy": 15}]
    scn = make(agents, [(3, 0, 10), (4, 0, 10)])
    assert solve_exact(scn) == [[0], []]  # a1 cannot reach either task (16 and 17 > 15)


def test_energy_budget_respected_at_the_boundary():
    """Energy exactly equal to the budget is feasible; one unit over is not."""
    agents = [{"start": [0, 0], "end": [0, 0], "energy": 6.0}]
    scn = make(agents, [(3, 0, 10), (4, 0, 30)])
    assert solve_exact(scn) == [[0]]  # the round trip to t1 costs 8 > 6 though t1 pays more
    bigger = make([{"start": [0, 0], "end": [0, 0], "energy": 8.0}], [(3, 0, 10), (4, 0, 30)])
    assert solve_exact(bigger) == [[0, 1]] or solve_exact(bigger) == [[1, 0]]


def test_capability_respected():
    """A task that requires 'lift' goes to the only agent with it, even though the other is closer."""
    agents = [{"start": [0, 0], "capabilities": ["survey"]}, {"start": [10, 0], "capabilities": ["lift"]}]
    scn = make(agents, [(1, 0, 50, "lift"), (2, 0, 50, "survey")])
    paths = solve_exact(scn)
    assert 0 in paths[1] and 0 not in paths[0]
    assert evaluate(scn.problem, paths).feasible


def test_no_tasks():
    """Without tasks every agent gets an empty path."""
    scn = generate("uniform", 3, 0, seed=0)
    assert solve_exact(scn) == [[], [], []]


def test_refuses_too_many_tasks():
    """More tasks than max_tasks raise a one-line ScenarioError naming the limit."""
    with pytest.raises(ScenarioError, match="at most 12 tasks") as info:
        solve_exact(generate("uniform", 2, 13, seed=0))
    assert "\n" not in str(info.value) and info.value.field == "tasks"
    with pytest.raises(ScenarioError, match="at most 4 tasks"):
        solve_exact(generate("uniform", 2, 5, seed=0), max_tasks=4)


@settings(max_examples=40, deadline=None)
@given(
    family=st.sampled_from(FAMILIES),
    n=st.integers(1, 3),
    m=st.integers(0, 5),
    seed=st.integers(0, 10**6),
    dim=st.sampled_from([2, 3]),
)
def test_matches_brute_force(family, n, m, seed, dim):
    """On random tiny scenarios of every family, solve_exact reaches the brute-force optimum, feasibly."""
    scn = generate(family, n, m, seed, dim=dim)
    ev = evaluate(scn.problem, solve_exact(scn))
    assert ev.conflicts == 0
    if all(not path_problems(scn.problem, i, []) for i in range(n)):
        assert ev.feasible, ev.problems
    assert ev.score == pytest.approx(brute_force(scn), abs=1e-6)


@pytest.mark.parametrize("family", FAMILIES)
def test_feasible_on_every_family(family):
    """The optimum of 4 agents x 10 tasks is feasible and conflict-free and covers each task at most once."""
    scn = generate(family, 4, 10, seed=3)
    paths = solve_exact(scn)
    ev = evaluate(scn.problem, paths)
    assert ev.feasible and ev.conflicts == 0, ev.problems
    assert sorted(j for path in paths for j in path) == sorted(set(j for path in paths for j in path))


def test_fast_enough():
    """3 agents x 9 tasks takes well under a second, 4 agents x 12 tasks well under a few seconds."""
    t0 = time.perf_counter()
    solve_exact(generate("uniform", 3, 9, seed=5))
    t1 = time.perf_counter()
    solve_exact(generate("hetero", 4, 12, seed=5))
    t2 = time.perf_counter()
    assert t1 - t0 < 0.5
    assert t2 - t1 < 3.0
