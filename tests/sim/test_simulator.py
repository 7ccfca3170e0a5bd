"""Tests of the in-process network simulator (aicbba_daemon.sim.simulator).

Topologies, disconnected graphs, the round cap, message/byte counting and seeded fault injection.
"""

from __future__ import annotations

import numpy as np
import pytest

from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Scenario
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.sim.simulator import SimConfig, default_round_cap, simulate
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.faults import FaultConfig, FaultInjector
from aicbba_daemon.transport.topology import adjacency, diameter
from aicbba_daemon.transport.wire import encode_bid


def chain(n: int = 4, spacing: float = 25.0, gap_after: int | None = None) -> Scenario:
    """``n`` agents on the x axis ``spacing`` apart (an extra 1000 after agent ``gap_after``),
    and two tasks near each agent, so every agent has something to bid on."""
    xs, x = [], 0.0
    for i in range(n):
        xs.append(x)
        x += spacing + (1000.0 if gap_after == i else 0.0)
    agents = [{"id": f"a{i}", "start": [xi, 0.0], "energy": 300.0} for i, xi in enumerate(xs)]
    tasks = [
        {"id": f"t{2 * i + k}", "position": [xi + 3.0 * (k + 1), 4.0], "reward": 40.0 + 3 * i + k}
        for i, xi in enumerate(xs)
        for k in range(2)
    ]
    return scenario_from_dict({"version": 1, "name": "chain", "agents": agents, "tasks": tasks})


def message_size(n_agents: int, n_tasks: int, mission: str, sender: int = 0, heuristic: str = "H1") -> int:
    """The msgpack size of one bid message (fixed for a given problem size, mission and heuristic)."""
    msg = BidMessage(
        sender, np.zeros(n_tasks), np.full(n_tasks, -1, dtype=np.int32), np.zeros(n_agents, dtype=np.int64), heuristic
    )
    return len(encode_bid(msg, mission))


# --------------------------------------------------------------------------- topologies


@pytest.mark.parametrize("topology", ["full", "ring", "line", "star", "geometric:30", "geometric:500"])
@pytest.mark.parametrize("heuristic", ["H1", "H2", "H3", "H4"])
def test_every_topology_converges(topology: str, heuristic: str) -> None:
    """On every connected topology (geometric:30 links the 25-apart chain only to its neighbours,
    a line of diameter 3) CBBA converges: agents agree, no conflicts, within the round cap."""
    scn = chain()
    adj = adjacency(topology, scn.n_agents, scn.problem.start)
    assert diameter(adj) is not None  # connected, as the test intends
    res = solve(scn, "cbba", heuristic, network=SimConfig(topology=topology)).to_json()
    assert res["converged"] is True
    assert res["metrics"]["agree"] is True and res["metrics"]["connected"] is True
    assert res["conflicts"] == 0
    assert res["tasks_assigned"] > 0
    assert "components" not in res
    assert res["metrics"]["rounds"] <= default_round_cap(scn.problem, diameter(adj), 0)


def test_sparser_graphs_need_at_least_as_many_rounds_on_a_line() -> None:
    """Information needs D hops to cross a graph of diameter D: the line (D = 5 for 6 agents) never
    converges in fewer rounds than the full graph (D = 1), and both end at the same H2 assignment."""
    scn = chain(6)
    full = solve(scn, "cbba", "H2", network=SimConfig(topology="full")).to_json()
    line = solve(scn, "cbba", "H2", network=SimConfig(topology="line")).to_json()
    assert line["converged"] and full["converged"]
    assert line["metrics"]["rounds"] >= full["metrics"]["rounds"]
    assert line["assignment"] == full["assignment"]


def test_disconnected_geometric_graph_is_reported_and_terminates() -> None:
    """Two groups 1000 apart under geometric:30 form two components: the run is reported with
    ``connected: false`` and the components by agent id, it stops by quiescence well before the
    round cap (not by hitting it), and the result is still conflict-free after resolution."""
    scn = chain(4, gap_after=1)
    res = solve(scn, "cbba", "H1", network=SimConfig(topology="geometric:30")).to_json()
    m = res["metrics"]
    assert m["connected"] is False
    assert sorted(map(sorted, res["components"])) == [["a0", "a1"], ["a2", "a3"]]
    cap = default_round_cap(scn.problem, 1, 0)
    assert m["rounds"] < cap
    out = simulate(scn.problem, "H1", SimConfig(topology="geometric:30"))
    assert out.connected is False and out.rounds == m["rounds"]
    assert [sorted(c) for c in out.components] == [[0, 1], [2, 3]]
    held = [t for tids in res["assignment"].values() for t in tids]
    assert len(held) == len(set(held))
    assert res["feasible"] is True


def test_disconnected_graph_with_competing_components_is_not_called_converged() -> None:
    """When two components both want a task they cannot negotiate over, the run is not reported as
    converged (agents of different components disagree) and the double claim is counted."""
    scn = scenario_from_dict(
        {
            "version": 1,
            "name": "split",
            "agents": [{"id": "a0", "start": [0, 0]}, {"id": "a1", "start": [100, 0]}],
            "tasks": [{"id": "mid", "position": [50, 0], "reward": 80}],
        }
    )
    res = solve(scn, "cbba", "H1", network=SimConfig(topology="geometric:10")).to_json()
    assert res["metrics"]["connected"] is False
    assert res["converged"] is False and res["metrics"]["agree"] is False
    assert res["conflicts"] == 1
    assert res["assignment"] == {"a0": ["mid"], "a1": []}  # the tie goes to the lower index


# --------------------------------------------------------------------------- round cap


def test_round_cap_reports_not_converged() -> None:
    """A run stopped by ``max_rounds`` before it settles reports ``converged: false``, exactly the
    capped number of rounds and no convergence time; the uncapped run needs more rounds."""
    scn = generate("uniform", 4, 12, 1)
    free = solve(scn, "cbba", "H1").to_json()
    assert free["converged"] and free["metrics"]["rounds"] > 1
    capped = solve(scn, "cbba", "H1", network=SimConfig(max_rounds=1)).to_json()
    assert capped["converged"] is False
    assert capped["metrics"]["rounds"] == 1
    assert capped["metrics"]["time_to_converge_s"] is None
    out = simulate(scn.problem, "H1", SimConfig(max_rounds=free["metrics"]["rounds"] - 1))
    assert out.converged is False


def test_simconfig_rejects_bad_values() -> None:
    """Out-of-range simulator parameters are refused with a message naming the parameter."""
    for kwargs, name in (
        ({"drop": 1.0}, "drop"),
        ({"drop": -0.1}, "drop"),
        ({"duplicate": 1.5}, "duplicate"),
        ({"delay": -1}, "delay"),
        ({"max_rounds": 0}, "max_rounds"),
    ):
        with pytest.raises(ValueError, match=f"^{name}:"):
            SimConfig(**kwargs)


# --------------------------------------------------------------------------- counting


@pytest.mark.parametrize("topology, degree_sum", [("full", 5 * 4), ("ring", 2 * 5), ("line", 2 * 4), ("star", 2 * 4)])
def test_messages_sent_counts_link_transmissions(topology: str, degree_sum: int) -> None:
    """Every agent broadcasts once a round to each neighbour: messages_sent = rounds * sum of
    degrees (5 agents), nothing is dropped without drop, and bytes_sent is messages_sent times the
    msgpack size of one bid message (all messages have the same size here)."""
    scn = generate("uniform", 5, 7, 3)
    out = simulate(scn.problem, "H1", SimConfig(topology=topology))
    assert out.converged
    assert out.messages_sent == out.rounds * degree_sum
    assert out.messages_dropped == 0
    assert out.bytes_sent > 0
    assert out.bytes_sent == out.messages_sent * message_size(5, 7, "sim")


def test_solve_bytes_use_the_scenario_name_as_mission() -> None:
    """Through ``solve`` the mission on the wire is the scenario's name, so bytes_sent is
    messages_sent times the size of a message carrying that name (longer name, more bytes)."""
    scn = generate("uniform", 3, 5, 2, name="a-rather-long-mission-name")
    res = solve(scn, "cbba", "H3").to_json()
    m = res["metrics"]
    assert m["bytes_sent"] == m["messages_sent"] * message_size(3, 5, scn.name, heuristic="H3")
    assert message_size(3, 5, scn.name) > message_size(3, 5, "sim")


def test_single_agent_sends_nothing() -> None:
    """A lone agent has no neighbours: zero messages and bytes, yet it converges with its plan."""
    res = solve(generate("loose", 1, 4, 0), "cbba", "H1").to_json()
    m = res["metrics"]
    assert (m["messages_sent"], m["bytes_sent"], m["messages_dropped"]) == (0, 0, 0)
    assert res["converged"] and res["tasks_assigned"] > 0


def test_drops_are_counted_and_bounded_by_sent() -> None:
    """With drop 0.3 some link messages are dropped (counted), never more than were sent, and
    the drop rate is roughly the configured probability."""
    scn = generate("uniform", 5, 9, 4)
    out = simulate(scn.problem, "H1", SimConfig(drop=0.3, seed=1))
    assert out.converged
    assert 0 < out.messages_dropped <= out.messages_sent
    assert 0.15 < out.messages_dropped / out.messages_sent < 0.45
    assert out.bytes_sent == out.messages_sent * message_size(5, 9, "sim")


def test_duplicates_do_not_break_convergence() -> None:
    """Duplicated deliveries (probability 0.5) are harmless: CBBA with H2 converges to the same
    assignment as on a clean network."""
    scn = generate("clustered", 4, 9, 5)
    clean = simulate(scn.problem, "H2", SimConfig())
    dup = simulate(scn.problem, "H2", SimConfig(duplicate=0.5, delay=1, seed=3))
    assert dup.converged and dup.conflicts == 0
    assert dup.paths == clean.paths


# --------------------------------------------------------------------------- seeded faults


def test_same_seed_same_drops_different_seed_different_drops() -> None:
    """The fault injection is seeded: the same seed reproduces the drop count, rounds and final
    plans exactly; across several seeds the drop pattern differs."""
    scn = generate("uniform", 5, 9, 6)
    cfg = SimConfig(drop=0.3, delay=1, seed=11)
    a, b = simulate(scn.problem, "H1", cfg), simulate(scn.problem, "H1", cfg)
    assert (a.messages_dropped, a.rounds, a.paths, a.messages_sent) == (
        b.messages_dropped,
        b.rounds,
        b.paths,
        b.messages_sent,
    )
    assert all(np.array_equal(x.y, y.y) and np.array_equal(x.z, y.z) for x, y in zip(a.states, b.states))
    runs = {
        (o.messages_dropped, o.rounds)
        for o in (simulate(scn.problem, "H1", SimConfig(drop=0.3, delay=1, seed=s)) for s in range(6))
    }
    assert len(runs) > 1


def test_fault_injector_streams_are_seeded() -> None:
    """A FaultInjector's delivery decisions are a function of (seed, stream): equal for equal
    arguments, different when either changes."""
    cfg = FaultConfig(drop=0.3, latency=2)

    def pattern(seed: int, stream: int) -> list[list[int]]:
        inj = FaultInjector(cfg, seed, stream=stream)
        return [inj.round_deliveries() for _ in range(200)]

    assert pattern(1, 0) == pattern(1, 0)
    assert pattern(1, 0) != pattern(2, 0)
    assert pattern(1, 0) != pattern(1, 1)
    drops = sum(1 for d in pattern(1, 0) if not d)
    assert 30 < drops < 90
    assert all(0 <= x <= 2 for d in pattern(3, 2) for x in d)
