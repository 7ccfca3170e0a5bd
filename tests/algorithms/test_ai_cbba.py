"""AI-CBBA, the oracle and heuristic agreement across agents, through the solve() entry point."""

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.heuristics import HEURISTICS
from aicbba_daemon.core.validate import loads_scenario
from aicbba_daemon.learned import select_heuristic
from aicbba_daemon.sim.simulator import simulate
from aicbba_daemon.solve import solve


@pytest.mark.parametrize("family", ["uniform", "depot", "hetero"])
def test_ai_cbba_runs_cbba_with_the_predicted_best_heuristic(family):
    """The result names the chosen heuristic and the four predictions; the chosen one has the top prediction."""
    scn = generate(family, 4, 15, 2)
    res = solve(scn, "ai-cbba").to_json()
    assert res["algorithm"] == "ai-cbba" and set(res["predictions"]) == set(HEURISTICS)
    assert res["heuristic"] == max(res["predictions"], key=res["predictions"].get)
    assert res["assignment"] == solve(scn, "cbba", res["heuristic"]).assignment
    assert solve(scn, "cbba", "auto").assignment == res["assignment"]


def test_every_agent_computes_the_same_choice_from_the_announced_mission():
    """The mission as each agent receives it (JSON text) yields the same heuristic as the orchestrator's copy."""
    scn = generate("clustered", 6, 30, 5)
    received = loads_scenario(scn.dumps())
    assert select_heuristic(received) == select_heuristic(scn)


def test_oracle_keeps_the_best_of_the_four():
    """The oracle's score is the best CBBA score over H1..H4 and it reports all four."""
    scn = generate("tight", 4, 15, 1)
    res = solve(scn, "oracle").to_json()
    runs = {h: solve(scn, "cbba", h).score for h in HEURISTICS}
    assert res["scores"] == pytest.approx(runs)
    assert res["score"] == pytest.approx(max(runs.values()))


def test_a_heuristic_mismatch_between_agents_is_detected_and_reported():
    """Agents bidding with different heuristics ignore each other's bids and the run reports the mismatch."""
    p = generate("uniform", 3, 10, 0).problem
    out = simulate(p, ["H1", "H1", "H3"])
    assert out.heuristic_mismatches > 0
    assert out.metrics()["heuristic_mismatches"] == out.heuristic_mismatches
    assert not out.agree and not out.converged  # the H3 agent never adopts the H1 agents' view
    same = simulate(p, "H1")
    assert same.heuristic_mismatches == 0
