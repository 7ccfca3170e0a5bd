"""The improvement phase over real Zenoh on loopback: agent processes agree, run the phase over
``phase/<id>`` and the orchestrator's verdict holds on the improved allocation; with 20 % of the
messages dropped (the receivers' fault injection, phase messages included) it still ends on the
same paths; ``--no-improve`` keeps plain CBBA's (multicast off, explicit endpoints, bounded,
every process reaped)."""

from __future__ import annotations

import secrets

import pytest
from hand_agents import processes_of  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.algorithms.improve import improve_paths
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.scoring import evaluate, paths_from_assignment
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.orchestrator import run_swarm

pytestmark = pytest.mark.zenoh


def _swarm(scn, **kw):
    name = f"test-{secrets.token_hex(4)}"
    result, code = run_swarm(scn, SwarmOptions(swarm=name, progress=False, heuristic="H2", timeout_s=40.0, **kw))
    assert processes_of(name) == []
    return result, code


@pytest.fixture(scope="module")
def scn():
    return generate("uniform", 5, 20, seed=2)


@pytest.fixture(scope="module")
def plain(scn):
    return _swarm(scn, improve=False)


def test_no_improve_is_plain_cbba(scn, plain):
    result, code = plain
    assert code == 0 and result["conflicts"] == 0 and "improve" not in result["metrics"]


@pytest.mark.parametrize("drop", [0.0, 0.2])
def test_the_swarm_agrees_on_the_improved_allocation(scn, plain, drop):
    """Exit 0 on the improved allocation (every agent's digest equal, so every agent holds the
    same paths): conflict-free, feasible, the rounds of the in-process phase from plain CBBA's
    agreed paths, a higher score; the figures the result reports are those of the phase."""
    result, code = _swarm(scn, improve=True, drop=drop)
    assert code == 0 and result["converged"] and result["conflicts"] == 0 and result["feasible"]
    m = result["metrics"]
    assert m["agreement"] == 1.0 and m["distinct_digests"] == 1
    base = paths_from_assignment(scn, plain[0]["assignment"])
    ref = improve_paths(scn.problem, base, incremental=False)
    got = paths_from_assignment(scn, result["assignment"])
    assert got == ref.paths  # H2's CBBA agreement is the same under drops: so is the phase's result
    phase = m["improve"]
    assert phase["score_before"] == pytest.approx(plain[0]["score"], abs=1e-5)
    assert phase["score_after"] == pytest.approx(result["score"]) == pytest.approx(ref.score_after)
    assert result["score"] > plain[0]["score"] and evaluate(scn.problem, got).conflicts == 0
    assert phase["rounds"] == ref.rounds and phase["timeouts"] == 0
    assert phase["messages_sent"] >= scn.n_agents * ref.rounds and sum(phase["moves"].values()) > 0
    # the agents' CPU in the phase, summed: every agent built an improver and bid in each round
    rows = [a["phase"] for a in m["per_agent"].values() if a["alive"]]
    assert phase["cpu_s"] > 0 and all("phase_cpu_ms" in a for a in rows)
    assert phase["cpu_s"] == pytest.approx(sum(a["phase_cpu_ms"] for a in rows) / 1000.0)
