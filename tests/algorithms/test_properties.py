"""Property tests of every allocation algorithm on random scenarios of every family.

Each result is checked against an independent scorer written here from docs/formats.md, "The problem"
(``math.dist`` over the scenario JSON; the project's scoring is only used as a second opinion
on feasibility), and CBBA is checked against the theory of Choi, Brunet, How (2009): with a
DMG score (H2 = reward) it reaches the sequential greedy (SGA) assignment on any connected
graph, under message loss and delay as well.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import aicbba_daemon
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.heuristics import HEURISTICS
from aicbba_daemon.core.model import Scenario
from aicbba_daemon.core.scoring import evaluate, paths_from_assignment
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.sim.simulator import SimConfig
from aicbba_daemon.solve import solve

#: (algorithm, heuristic) pairs every property runs over.
RUNS: list[tuple[str, str]] = (
    [("cbba", h) for h in HEURISTICS]
    + [("icba", h) for h in HEURISTICS]
    + [("greedy", h) for h in HEURISTICS]
    + [("prim", "H1"), ("exact", "H1")]
    + [("oracle", "H1")]  # CBBA with each heuristic, best kept: needs no learned weights
)


def _learned_selector_works() -> bool:
    """Whether ai-cbba can run: the shipped weights exist and load for the current features."""
    if not (Path(aicbba_daemon.__file__).parent / "learned" / "weights" / "gcn.npz").exists():
        return False
    try:
        solve(generate("uniform", 2, 3, 0), "ai-cbba", "auto")
    except Exception:  # weights still being built (e.g. for another feature version): skip ai-cbba
        return False
    return True


if _learned_selector_works():
    RUNS += [("ai-cbba", "auto")]

#: Metrics that measure wall-clock time and so differ between two identical runs.
TIMING_KEYS = ("wall_s", "time_to_converge_s")
TOL = 1e-6

#: Budgets chosen so the whole file runs in about 20 s on 2 cores.
HEAVY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

scenarios = st.builds(
    lambda family, n, m, seed, dim: generate(family, n, m, seed, dim=dim),
    family=st.sampled_from(FAMILIES),
    n=st.integers(1, 5),
    m=st.integers(0, 9),
    seed=st.integers(0, 100_000),
    dim=st.sampled_from([2, 2, 3]),
)


# --------------------------------------------------------------------------- independent scorer


def reference(doc: dict[str, Any], assignment: dict[str, list[str]]) -> dict[str, Any]:
    """Score, distances and feasibility of ``assignment`` by the contract's definition, from the JSON.

    D = start -> t1 -> ... -> tk (-> end if the agent has one; an empty path with an end still
    costs start -> end); energy = energy_per_distance * D; Theta = sum of rewards - energy.
    """
    agents = {a["id"]: a for a in doc["agents"]}
    tasks = {t["id"]: t for t in doc["tasks"]}
    score = total = 0.0
    problems: list[str] = []
    owners: dict[str, str] = {}
    for aid, tids in assignment.items():
        a = agents[aid]
        for t in tids:
            if t in owners:
                problems.append(f"{t} held by {owners[t]} and {aid}")
            owners[t] = aid
        pts = [a["start"]] + [tasks[t]["position"] for t in tids]
        if a.get("end") is not None:
            pts.append(a["end"])
        d = sum(math.dist(p, q) for p, q in zip(pts, pts[1:]))
        energy = a.get("energy_per_distance", 1.0) * d
        budget = math.inf if a.get("energy") is None else a["energy"]
        if energy > budget + 1e-6:
            problems.append(f"{aid}: energy {energy} > {budget}")
        if a.get("capacity") is not None and len(tids) > a["capacity"]:
            problems.append(f"{aid}: {len(tids)} tasks > capacity {a['capacity']}")
        caps = a.get("capabilities")
        for t in tids:
            need = tasks[t].get("requires")
            if need is not None and caps is not None and need not in caps:
                problems.append(f"{aid}: lacks {need} for {t}")
        total += d
        score += sum(tasks[t]["reward"] for t in tids) - energy
    return {
        "score": score,
        "total_distance": total,
        "average_distance": total / len(doc["agents"]),
        "tasks_assigned": len(owners),
        "problems": problems,
    }


def doc_of(scn: Scenario) -> dict[str, Any]:
    """The scenario as its JSON file would hold it."""
    return json.loads(scn.dumps())


def strip_timing(result: dict[str, Any]) -> str:
    """The result as JSON without the wall-clock fields."""
    r = dict(result)
    r["metrics"] = {k: v for k, v in r["metrics"].items() if k not in TIMING_KEYS}
    return json.dumps(r, sort_keys=True)


def check_result(scn: Scenario, res: dict[str, Any]) -> None:
    """Every property a result of any algorithm must have (see the test docstrings)."""
    doc = doc_of(scn)
    label = f"{res['algorithm']}/{res['heuristic']} on {scn.name}"
    assignment = res["assignment"]
    assert list(assignment) == list(scn.agent_ids), label
    held = [t for tids in assignment.values() for t in tids]
    assert len(held) == len(set(held)), f"{label}: a task is in two agents' lists: {assignment}"
    assert set(held) <= set(scn.task_ids), label
    assert res["conflicts"] == 0, label
    ref = reference(doc, assignment)
    assert ref["problems"] == [], f"{label}: infeasible by the contract: {ref['problems']}"
    assert res["feasible"] is True, label
    ev = evaluate(scn.problem, paths_from_assignment(scn, assignment))
    assert ev.feasible and ev.conflicts == 0, f"{label}: {ev.problems}"
    for key in ("score", "total_distance", "average_distance"):
        assert res[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-9), f"{label}: {key}"
    assert res["tasks_assigned"] == ref["tasks_assigned"], label
    if res["algorithm"] in ("cbba", "icba", "ai-cbba", "oracle"):
        assert res["converged"] is True, label
        assert res["metrics"]["agree"] is True, label


# --------------------------------------------------------------------------- properties


@HEAVY
@given(scn=scenarios)
def test_every_algorithm_gives_a_feasible_conflict_free_correctly_scored_result(scn: Scenario) -> None:
    """Every algorithm/heuristic returns a feasible, conflict-free allocation listing every agent,
    whose score, distances and task count equal an independent recomputation; CBBA converges with
    all agents agreeing."""
    for algorithm, heuristic in RUNS:
        check_result(scn, solve(scn, algorithm, heuristic).to_json())


@HEAVY
@given(scn=scenarios)
def test_same_seed_gives_the_same_result(scn: Scenario) -> None:
    """Two runs with the same arguments (including a lossy, delayed network) give identical JSON
    apart from wall-clock timings."""
    for algorithm, heuristic in RUNS:
        a = solve(scn, algorithm, heuristic, network=SimConfig(drop=0.2, delay=1, seed=7)).to_json()
        b = solve(scn, algorithm, heuristic, network=SimConfig(drop=0.2, delay=1, seed=7)).to_json()
        assert strip_timing(a) == strip_timing(b), f"{algorithm}/{heuristic}"


@HEAVY
@given(scn=scenarios)
def test_exact_is_at_least_as_good_as_every_other_algorithm(scn: Scenario) -> None:
    """``exact`` maximises the contract's score, so no algorithm scores more (tolerance 1e-6)."""
    best = solve(scn, "exact").score
    for algorithm, heuristic in RUNS:
        res = solve(scn, algorithm, heuristic).to_json()
        assert res["score"] <= best + TOL, f"{algorithm}/{heuristic} beats exact: {res['score']} > {best}"


@FAST
@given(scn=scenarios, topology=st.sampled_from(["full", "ring", "line", "star"]))
def test_cbba_with_dmg_h2_equals_sequential_greedy(scn: Scenario, topology: str) -> None:
    """With H2 (reward only, always DMG) CBBA's assignment, including path order, equals SGA's
    (Theorem 1 of Choi et al. 2009) on every connected topology, and the run reports DMG."""
    greedy = solve(scn, "greedy", "H2").to_json()
    res = solve(scn, "cbba", "H2", network=SimConfig(topology=topology)).to_json()
    assert res["converged"] and res["metrics"]["agree"]
    assert res["assignment"] == greedy["assignment"]
    assert res["metrics"]["dmg"] is True


@FAST
@given(scn=scenarios, topology=st.sampled_from(["full", "ring", "line"]), seed=st.integers(0, 1000))
def test_cbba_with_drop_still_converges_conflict_free(scn: Scenario, topology: str, seed: int) -> None:
    """With 30 % of link messages dropped on a connected graph, CBBA (every heuristic) still
    converges to an agreed, conflict-free, feasible allocation; with H2 it is the loss-free one."""
    for h in HEURISTICS:
        res = solve(scn, "cbba", h, network=SimConfig(topology=topology, drop=0.3, seed=seed)).to_json()
        check_result(scn, res)
        assert res["metrics"]["connected"] is True
        if scn.n_agents > 1 and res["metrics"]["messages_sent"] >= 30:
            assert res["metrics"]["messages_dropped"] > 0
    lossless = solve(scn, "cbba", "H2", network=SimConfig(topology=topology)).to_json()
    lossy = solve(scn, "cbba", "H2", network=SimConfig(topology=topology, drop=0.3, seed=seed)).to_json()
    assert lossy["assignment"] == lossless["assignment"]


@FAST
@given(scn=scenarios, topology=st.sampled_from(["full", "ring", "star"]), seed=st.integers(0, 1000))
def test_cbba_with_delay_still_converges_conflict_free(scn: Scenario, topology: str, seed: int) -> None:
    """With messages delayed by up to 2 extra rounds, CBBA (every heuristic) still converges to an
    agreed, conflict-free, feasible allocation; with H2 it is the undelayed (SGA) one."""
    for h in HEURISTICS:
        check_result(scn, solve(scn, "cbba", h, network=SimConfig(topology=topology, delay=2, seed=seed)).to_json())
    prompt = solve(scn, "cbba", "H2", network=SimConfig(topology=topology)).to_json()
    late = solve(scn, "cbba", "H2", network=SimConfig(topology=topology, delay=2, seed=seed)).to_json()
    assert late["assignment"] == prompt["assignment"]


def test_drop_and_delay_cost_rounds_on_average() -> None:
    """Over a fixed batch of scenarios, losing 30 % of messages (or delaying them 2 rounds) does not
    make CBBA converge in fewer rounds on average than a perfect network."""
    batch = [generate(f, 4, 8, s) for f in FAMILIES for s in range(5)]
    base = [solve(scn, "cbba", "H1").metrics["rounds"] for scn in batch]
    lossy = [
        solve(scn, "cbba", "H1", network=SimConfig(drop=0.3, seed=s)).metrics["rounds"] for s, scn in enumerate(batch)
    ]
    late = [
        solve(scn, "cbba", "H1", network=SimConfig(delay=2, seed=s)).metrics["rounds"] for s, scn in enumerate(batch)
    ]
    assert sum(lossy) / len(batch) >= sum(base) / len(batch)
    assert sum(late) / len(batch) >= sum(base) / len(batch)
    assert sum(lossy) > sum(base)  # the loss is really felt somewhere


@pytest.mark.parametrize("heuristic", HEURISTICS)
def test_greedy_with_no_tasks_assigns_nothing(heuristic: str) -> None:
    """A scenario without tasks is valid; greedy (SGA) returns an empty path for every agent
    instead of crashing on an empty argmax, scored correctly."""
    scn = generate("uniform", 2, 0, 0)
    res = solve(scn, "greedy", heuristic).to_json()
    assert res["assignment"] == {"a0": [], "a1": []}
    check_result(scn, res)


def test_other_algorithms_with_no_tasks_assign_nothing() -> None:
    """Without tasks, cbba, icba, prim and exact return empty, feasible, correctly scored results."""
    scn = generate("depot", 3, 0, 4)
    for algorithm in ("cbba", "icba", "prim", "exact"):
        res = solve(scn, algorithm, "H1").to_json()
        assert res["assignment"] == {"a0": [], "a1": [], "a2": []}
        check_result(scn, res)


def non_dmg_scenario() -> Scenario:
    """H1 is not DMG here, by construction.

    a0 starts and ends at the origin; task A at (100, 0) (reward 250), task B right next to it at
    (101, 0) (reward 210). Alone, A costs a 200 round trip (H1 = 50) and B 202 (H1 = 8). Once A is
    in the path, B's detour is 100->101->0 minus 100->0 = 2, so B's H1 score rises to 208 > 8.
    a1 (open path at (100, 60)) competes for both, so conflicts are possible.
    """
    return scenario_from_dict(
        {
            "version": 1,
            "name": "non-dmg",
            "agents": [{"id": "a0", "start": [0, 0], "end": [0, 0]}, {"id": "a1", "start": [100, 60]}],
            "tasks": [
                {"id": "A", "position": [100, 0], "reward": 250.0},
                {"id": "B", "position": [101, 0], "reward": 210.0},
            ],
        }
    )


def test_h1_raw_scores_that_break_dmg_are_reported_and_stay_conflict_free() -> None:
    """On a scenario built so that H1's raw scores rise as the bundle grows, CBBA reports
    ``dmg: false`` (with violations counted) and still returns a converged, conflict-free result;
    H2 on the same scenario reports ``dmg: true``."""
    scn = non_dmg_scenario()
    res = solve(scn, "cbba", "H1").to_json()
    assert res["metrics"]["dmg"] is False
    assert res["metrics"]["dmg_violations"] >= 1
    check_result(scn, res)
    one = scenario_from_dict({**doc_of(scn), "agents": doc_of(scn)["agents"][:1]})
    alone = solve(one, "cbba", "H1").to_json()
    assert alone["metrics"]["dmg"] is False
    assert sorted(alone["assignment"]["a0"]) == ["A", "B"]
    assert solve(scn, "cbba", "H2").metrics["dmg"] is True
