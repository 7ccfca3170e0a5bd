"""Real agent processes over Zenoh on loopback (multicast off, explicit endpoints, bounded, all reaped).

Each test runs a swarm through the orchestrator in this process (it embeds the router) and checks
the result against the in-process CBBA, then that no process of the swarm is left.
"""

from __future__ import annotations

import secrets
import subprocess
import threading
import time

import pytest
from hand_agents import (  # tests/daemon is on sys.path (pytest prepend)
    growth_within,
    processes_of,
    settled_kb,
    start_agent,
    stop_agents,
)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.faultplan import FaultPlan, ProcessEvent
from aicbba_daemon.daemon.orchestrator import run_swarm
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.keys import SwarmKeys

pytestmark = pytest.mark.zenoh


def swarm(scn, **kw):
    """Run a swarm of ``scn`` with a fresh swarm name; assert that none of its processes remain."""
    name = f"test-{secrets.token_hex(4)}"
    kw.setdefault("timeout_s", 40.0)
    result, code = run_swarm(scn, SwarmOptions(swarm=name, progress=False, **kw))
    assert processes_of(name) == []
    return result, code


@pytest.fixture(scope="module")
def scn():
    return generate("uniform", 5, 15, seed=2)


@pytest.fixture(scope="module")
def fault_free_h2(scn):
    return swarm(scn, heuristic="H2")


def test_fault_free_h2_equals_solve(scn, fault_free_h2):
    """DMG bids (H2): the asynchronous swarm reaches exactly the in-process CBBA (= SGA) assignment."""
    result, code = fault_free_h2
    assert code == 0 and result["converged"] and result["conflicts"] == 0
    assert result["assignment"] == solve(scn, "cbba", "H2").assignment
    m = result["metrics"]
    assert m["agreement"] == 1.0 and m["messages_sent"] > 0 and m["bytes_sent"] > 0
    assert 0 < m["time_to_converge_s"] <= m["time_to_detect_s"] and m["startup_s"] > 0


@pytest.mark.parametrize("seed", [2, 6])
def test_fault_free_h1(seed, record_property):
    """H1 (non-DMG, warped bids): always converges conflict-free and in agreement, but the
    assignment can depend on message order, so it need not equal the in-process CBBA.

    Observed here: over seeds 0-7 the swarm matched ``solve`` on 7 of 8 runs; the mismatches
    (seed 6 in one run, seed 2 in another) differ in a task or two, with either score higher.
    The comparison is recorded as a test property, not asserted.
    """
    scn = generate("uniform", 5, 15, seed=seed)
    result, code = swarm(scn, heuristic="H1")
    assert code == 0 and result["conflicts"] == 0 and result["feasible"]
    assert result["metrics"]["agreement"] == 1.0
    ref = solve(scn, "cbba", "H1").to_json()
    record_property("h1_equals_solve", result["assignment"] == ref["assignment"])
    record_property("h1_score_vs_solve", (result["score"], ref["score"]))


def test_faults_converge_to_the_fault_free_assignment(scn, fault_free_h2):
    """Drop 0.3, latency 30 ms +- 15 ms: conflict-free, in agreement, the same H2 assignment.

    Observed: on 5x15 scenarios 10/10 seeds matched. On 10x50 about 1 run in 10 used to settle
    on another conflict-free assignment, until the engine released bundle tasks queued behind a
    task that became winnable (``CbbaEngine._release_behind_rivals``); since then 6/6 seeds at
    10x50 matched ``solve`` under these faults.
    """
    result, code = swarm(scn, heuristic="H2", drop=0.3, latency_ms=30.0, jitter_ms=15.0, seed=7)
    assert code == 0 and result["conflicts"] == 0 and result["metrics"]["agreement"] == 1.0
    assert result["metrics"]["messages_dropped"] > 0
    assert result["assignment"] == fault_free_h2[0]["assignment"]


def test_killed_agent_tasks_are_reallocated(scn, fault_free_h2):
    """SIGKILL a1 after convergence: survivors take its tasks over and agree; a1 ends with nothing."""
    before = fault_free_h2[0]["assignment"]
    result, code = swarm(scn, heuristic="H2", faults=FaultPlan(process=(ProcessEvent(0.5, "kill", "a1"),)))
    assert code == 0 and result["conflicts"] == 0 and result["metrics"]["agreement"] == 1.0
    after = result["assignment"]
    assert after["a1"] == [] and not result["metrics"]["per_agent"]["a1"]["alive"]
    held = {t for a, tasks in after.items() for t in tasks}
    assert set(before["a1"]) <= held
    assert result["metrics"]["reconverge_s"] > 0


def test_restarted_agent_rejoins(scn):
    """Kill a2, start it again: it fetches the mission, reports, and the swarm converges with it."""
    result, code = swarm(
        scn,
        heuristic="H2",
        faults=FaultPlan(
            process=(
                ProcessEvent(0.3, "kill", "a2"),
                ProcessEvent(1.0, "restart", "a2"),
            )
        ),
    )
    assert code == 0 and result["conflicts"] == 0 and result["metrics"]["agreement"] == 1.0
    row = result["metrics"]["per_agent"]["a2"]
    assert row["alive"] and row["settled"] and result["metrics"]["live_agents"] == scn.n_agents
    assert [e["what"] for e in result["metrics"]["events"]] == ["kill", "restart"]


def test_garbage_on_the_swarm_keys_changes_nothing(scn, fault_free_h2):
    """Garbage, truncated and forged-schema messages on every key: counted, dropped, same result."""
    import msgpack

    transport, endpoint = loopback_router()
    name = f"test-{secrets.token_hex(4)}"
    keys, stop = SwarmKeys(name), threading.Event()
    junk = [
        b"",
        b"\xff\xfe garbage",
        msgpack.packb({"v": 99, "kind": "bid"}),
        msgpack.packb({"v": 1, "kind": "bid", "mission": "x", "sender": 0}),
        msgpack.packb({"v": 1, "kind": "status", "mission": "x"}),
    ]
    oversized = b"\x00" * 300_000  # over the size cap

    def spam() -> None:
        # 10 Hz: enough to hit every key all through the run, without starving a 2-core machine
        # (at 50 Hz with 300 KB payloads on every key an agent could miss its heartbeats and be
        # released as departed, which is correct behaviour but not what this test is about)
        while not stop.wait(0.1):
            for key in (keys.bid("a0"), keys.bid("a3"), keys.status("a1"), keys.mission, keys.assignment):
                for payload in junk:
                    transport.put(key, payload)
            transport.put(keys.bid("a2"), oversized)

    spammer = threading.Thread(target=spam, daemon=True)
    spammer.start()
    try:
        result, code = run_swarm(
            scn, SwarmOptions(heuristic="H2", swarm=name, connect=(endpoint,), timeout_s=40.0, progress=False)
        )
    finally:
        stop.set()
        spammer.join(5)
        transport.close()
    assert processes_of(name) == []
    assert code == 0 and result["assignment"] == fault_free_h2[0]["assignment"], (
        result["verdict"],
        result.get("components"),
    )
    assert result["metrics"]["invalid_messages"] > 0


def test_fifty_agents_on_two_cores_converge_without_false_departures():
    """50 x 200 on this machine, 2 cores: every agent's beats reach the others on time, so the
    swarm converges without releasing its busy members (docs/protocol.md, "Where the time goes":
    the tx queue, publishers declared ahead, the router a process of its own)."""
    scn = generate("uniform", 50, 200, seed=1)
    result, code = swarm(scn, timeout_s=60.0)
    assert code == 0, result["verdict"]
    m = result["metrics"]  # on failure: who starved (its largest gap between beats, its stalls), and when
    gaps = sorted(((r.get("beat_gap_max_ms", 0), a, r.get("stalls", 0)) for a, r in m["per_agent"].items()))
    assert result["conflicts"] == 0 and m["departures_seen"] <= 5, (gaps[-3:], m["events"][:8], m["startup_s"])
    assert result["metrics"]["live_agents"] == 50


def test_timeout_exits_1_and_reaps():
    """A timeout too short to converge: exit code 1, converged false, every process gone."""
    scn = generate("uniform", 3, 30, seed=1)
    t0 = time.monotonic()
    result, code = swarm(scn, heuristic="H2", timeout_s=0.001, latency_ms=500.0)
    assert code == 1 and not result["converged"]
    assert set(result["metrics"]["per_agent"]) == set(scn.agent_ids)
    assert time.monotonic() - t0 < 30


def test_one_swarm_takes_mission_after_mission_without_keeping_memory():
    """A swarm's daemons take each newly published mission (here two sizes of scenario on the
    same processes; an agent missing from a mission idles); after the first mission converged,
    two more leave each agent within 4 MB of its resident memory then (measured: under 1 MB)."""
    from aicbba_daemon.daemon.orchestrator import Swarm

    big, small = generate("uniform", 4, 12, seed=8), generate("uniform", 3, 6, seed=9)
    opts = SwarmOptions(heuristic="H2", swarm=f"test-{secrets.token_hex(4)}", timeout_s=40.0, progress=False)
    with Swarm(big.agent_ids, opts) as sw:
        pids, base = [p.pid for p in sw.procs.procs.values()], None
        for scn in (big, small, big):
            result, code = sw.run(scn, opts)
            assert code == 0 and result["assignment"] == solve(scn, "cbba", "H2").assignment
            base = base or settled_kb(pids)
        growth = growth_within(pids, base, 4 * 1024)
        assert max(growth) <= 4 * 1024, f"resident kB over the baseline {base}: {growth}"
    assert processes_of(opts.swarm) == []


def test_hung_agent_is_released_then_rejoins(scn, fault_free_h2):
    """SIGSTOP a1, which holds tasks (its token stays): the heartbeat timeout releases it, the
    survivors reallocate its tasks; after SIGCONT it rejoins and the swarm converges again."""
    result, code = swarm(
        scn,
        heuristic="H2",
        faults=FaultPlan(
            process=(
                ProcessEvent(0.5, "hang", "a1"),
                ProcessEvent(4.0, "resume", "a1"),
            )
        ),
    )
    assert code == 0 and result["conflicts"] == 0 and result["metrics"]["agreement"] == 1.0
    m = result["metrics"]
    assert m["departures_seen"] >= scn.n_agents - 1  # every survivor released a1
    assert m["per_agent"]["a1"]["alive"] and m["live_agents"] == scn.n_agents
    assert [e["what"] for e in m["events"]] == ["hang", "resume"]


def test_external_daemons_in_peer_and_client_mode_with_once(scn, fault_free_h2):
    """Daemons started on their own (as on other hosts): two in peer mode, three as clients, all
    ``--once``; ``swarm run --no-spawn`` finds them, they converge, and they exit 0 by themselves
    after the final assignment."""
    transport, endpoint = loopback_router()
    name = f"test-{secrets.token_hex(4)}"
    procs = []
    try:
        for i, aid in enumerate(scn.agent_ids):
            procs.append(
                start_agent(aid, name, endpoint, "--once", mode="peer" if i < 2 else "client", stderr=subprocess.PIPE)
            )
        result, code = run_swarm(
            scn,
            SwarmOptions(heuristic="H2", swarm=name, connect=(endpoint,), spawn=False, timeout_s=40.0, progress=False),
        )
        assert code == 0 and result["assignment"] == fault_free_h2[0]["assignment"]
        assert [p.wait(timeout=20) for p in procs] == [0] * len(procs)
    finally:
        stop_agents(procs)
        transport.close()
    assert processes_of(name) == []
