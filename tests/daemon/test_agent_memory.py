"""The daemon loop over the in-memory transport (threads, no Zenoh): agreement, faults, departures, garbage."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.scoring import evaluate, paths_from_assignment
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.daemon.monitor import SwarmMonitor
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, encode_mission

KEYS = SwarmKeys("mem")


class MemorySwarm:
    """N daemons in threads on one bus, plus a monitor; always stopped by the context manager."""

    def __init__(self, scn, heuristic="H2", fault=None, **mission_kw):
        self.scn, self.bus = scn, MemoryBus()
        self.orch = self.bus.open()
        self.monitor = SwarmMonitor(self.orch, KEYS, scn.agent_ids)
        self.mission = Mission(
            mission_id="m1",
            scenario=scn.to_json(),
            algorithm="cbba",
            heuristic=heuristic,
            seed=0,
            fault=fault or {},
            **mission_kw,
        )
        self.daemons, self.stops, self.threads = {}, {}, {}

    def __enter__(self):
        for aid in self.scn.agent_ids:
            self.start(aid)
        payload = encode_mission(self.mission)
        self.monitor.begin(self.scn, self.mission)
        self.orch.serve(KEYS.mission, lambda: payload)
        self.orch.put(KEYS.mission, payload)
        return self

    def start(self, aid):
        d = AgentDaemon(AgentConfig(id=aid, swarm=KEYS.swarm), self.bus.open())
        d.start()
        stop = threading.Event()
        t = threading.Thread(target=d.run, args=(stop,), daemon=True)
        t.start()
        self.daemons[aid], self.stops[aid], self.threads[aid] = d, stop, t

    def kill(self, aid):
        self.stops[aid].set()
        self.threads[aid].join(5)
        self.daemons[aid].transport.close()

    def wait(self, timeout=20.0, agreed=False):
        """The first snapshot that converged (or, with ``agreed``, agreed per component)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            snap = self.monitor.snapshot()
            if snap.converged or (agreed and snap.agreed):
                return snap
            time.sleep(0.005)
        raise AssertionError(f"no convergence in {timeout} s: {self.monitor.snapshot()}")

    def assignment(self, snap):
        return {
            self.scn.agent_ids[i]: [self.scn.task_ids[j] for j in st.path]
            for i, (st, _) in snap.statuses.items()
            if i in snap.live
        }

    def __exit__(self, *exc):
        for aid in list(self.daemons):
            self.kill(aid)
        self.orch.close()


@pytest.fixture(scope="module")
def scn():
    return generate("uniform", 4, 12, seed=3)


def test_fault_free_equals_solve(scn):
    """With DMG bids (H2) the asynchronous daemons reach the in-process CBBA (= SGA) assignment."""
    with MemorySwarm(scn, "H2") as sw:
        snap = sw.wait()
        assert sw.assignment(snap) == solve(scn, "cbba", "H2").assignment


def test_faults_converge_to_the_same_assignment(scn):
    """Drops, latency, jitter and duplicates change the timing, not the H2 result."""
    fault = {"drop": 0.3, "latency_ms": 10.0, "jitter_ms": 5.0, "duplicate": 0.2, "seed": 4}
    with MemorySwarm(scn, "H2", fault) as sw:
        snap = sw.wait()
        assert sw.assignment(snap) == solve(scn, "cbba", "H2").assignment
        assert sum(d.run_.injector.dropped for d in sw.daemons.values()) > 0


def test_departed_agent_tasks_are_reallocated(scn):
    """After an agent's session closes the others release its tasks, re-auction them and agree.

    (Survivors keep their own bundles, so the result is not SGA on the reduced scenario; in this
    fixture a3, idle before, can take over all of a0's tasks.)
    """
    with MemorySwarm(scn, "H2", dead_ms=500.0) as sw:
        before = sw.assignment(sw.wait())
        sw.kill("a0")
        snap = sw.wait()
        assert 0 not in snap.live
        after = sw.assignment(snap)
        held = [t for tasks in after.values() for t in tasks]
        assert len(held) == len(set(held))
        assert set(before["a0"]) <= set(held)
        assert evaluate(scn.problem, paths_from_assignment(scn, after)).feasible


def test_garbage_changes_nothing(scn):
    """Garbage and forged messages on the swarm's keys are counted and dropped; the result holds."""
    with MemorySwarm(scn, "H2") as sw:
        evil = sw.bus.open()
        for key in (KEYS.bid("a1"), KEYS.status("a1"), KEYS.mission, KEYS.assignment, KEYS.bid("zz")):
            for payload in (b"", b"\xff\x00garbage", b"\x93\x01\x02\x03"):
                evil.put(key, payload)
        snap = sw.wait()
        assert sw.assignment(snap) == solve(scn, "cbba", "H2").assignment
        assert all(d.counters["invalid"] > 0 or d.config.id == "a1" for d in sw.daemons.values())
        evil.close()


def test_heuristic_mismatch_is_counted(scn):
    """A bid of another heuristic is ignored by the engine and counted."""
    from aicbba_daemon.core.cbba import BidMessage
    from aicbba_daemon.transport.wire import encode_bid

    with MemorySwarm(scn, "H2") as sw:
        sw.wait()
        m = scn.n_tasks
        forged = BidMessage(1, np.full(m, 1e6), np.ones(m, dtype=np.int32), np.full(4, 2**40, dtype=np.int64), "H1")
        sw.orch.put(KEYS.bid("a1"), encode_bid(forged, "m1"))
        time.sleep(0.3)
        assert sw.monitor.refresh(5.0)  # statuses go on change: ask for the current counters
        snap = sw.wait()
        assert sw.assignment(snap) == solve(scn, "cbba", "H2").assignment
        assert snap.statuses[0][0].counters["heuristic_mismatches"] >= 1


@pytest.mark.parametrize("topology", ["ring", "line", "star"])
def test_restricted_topologies_reach_sga(scn, topology):
    """Agents hear only their neighbours (multi-hop relaying); with H2 the result is still SGA."""
    from aicbba_daemon.transport.topology import adjacency

    adj = adjacency(topology, scn.n_agents, scn.problem.start)
    fault = {"topology": topology, "neighbors": [sorted(int(j) for j in row.nonzero()[0]) for row in adj]}
    with MemorySwarm(scn, "H2", fault) as sw:
        snap = sw.wait()
        assert sw.assignment(snap) == solve(scn, "cbba", "H2").assignment
        assert sum(d.counters["filtered"] for d in sw.daemons.values()) > 0


def test_a_departure_that_splits_a_line_converges_per_component():
    """Line a0-a1-a2-a3: when a1 leaves, {a0} and {a2, a3} can no longer hear each other; each
    side agrees internally: the monitor sees agreement per component, which is not convergence."""
    from aicbba_daemon.daemon.monitor import live_components

    scn = generate("uniform", 4, 8, seed=5)
    fault = {"topology": "line", "neighbors": [[1], [0, 2], [1, 3], [2]]}
    with MemorySwarm(scn, "H2", fault) as sw:
        sw.wait()
        sw.kill("a1")
        snap = sw.wait(agreed=True)
        assert snap.groups == [[0], [2, 3]] == live_components({0, 2, 3}, fault["neighbors"])
        assert snap.agreed and not snap.converged and snap.departed == {1}
