"""Tests of the centralised reference (aicbba_daemon.algorithms.pyvrp_ref): equal to ``exact`` on
small scenarios of every family, feasible on larger ones (the CLI: tests/cli/test_solve_pyvrp.py)."""

from __future__ import annotations

import importlib.util

import pytest

from aicbba_daemon.algorithms.exact import solve_exact
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.scoring import evaluate
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.solve import solve

needs_pyvrp = pytest.mark.skipif(
    importlib.util.find_spec("pyvrp") is None,
    reason="pyvrp is not installed (pip install '.[pyvrp]')",
)


@needs_pyvrp
@pytest.mark.parametrize("family", FAMILIES)
def test_pyvrp_equals_the_exact_optimum_on_small_scenarios(family: str) -> None:
    from aicbba_daemon.algorithms.pyvrp_ref import solve_pyvrp

    for seed in (7, 8):
        scn = generate(family, 3, 9, seed=seed)
        got = evaluate(scn.problem, solve_pyvrp(scn, time_limit=0.2))
        assert got.feasible and got.conflicts == 0, got.problems
        best = evaluate(scn.problem, solve_exact(scn)).score
        assert got.score == pytest.approx(best, abs=1e-6), (family, seed)


@needs_pyvrp
def test_pyvrp_maps_open_paths_unlimited_budgets_capabilities_and_capacity() -> None:
    """An open path (no return leg), an unlimited agent with capacity 1, a capability only one
    agent has: the optimum by hand, and ``exact`` agrees."""
    doc = {
        "version": 1,
        "name": "hand",
        "agents": [
            {"id": "open", "start": [0, 0], "energy": 30.0, "capabilities": ["lift"]},
            {"id": "one", "start": [100, 0], "end": [100, 0], "capacity": 1, "energy_per_distance": 0.5},
        ],
        "tasks": [
            {"id": "t0", "position": [10, 0], "reward": 20.0, "requires": "lift"},
            {"id": "t1", "position": [25, 0], "reward": 20.0, "requires": "lift"},
            {"id": "t2", "position": [90, 0], "reward": 30.0},
            {"id": "t3", "position": [80, 0], "reward": 30.0},
            {"id": "t4", "position": [100, 40], "reward": 5.0},
        ],
    }
    scn = scenario_from_dict(doc)
    res = solve(scn, "pyvrp", time_limit=0.2)
    # open: 0 -> 10 -> 25 = 25 <= 30, no return leg; one: capacity 1, t2 (cost 10) beats t3 (cost 20)
    assert res.assignment == {"open": ["t0", "t1"], "one": ["t2"]}
    assert res.score == pytest.approx(40 - 25 + 30 - 10)
    assert res.score == pytest.approx(evaluate(scn.problem, solve_exact(scn)).score)
    assert res.verdict is not None and res.verdict["ok"]


@needs_pyvrp
def test_pyvrp_result_is_feasible_at_ten_by_fifty() -> None:
    for family in ("depot", "hetero"):
        scn = generate(family, 10, 50, seed=3)
        res = solve(scn, "pyvrp", time_limit=0.3)
        assert res.feasible and res.conflicts == 0
        cbba = solve(scn, "cbba", "H1")
        assert res.score >= cbba.score - 1e-6
