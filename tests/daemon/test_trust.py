"""Issue 8's reproductions on real swarms: each used to end with exit 0 and ``converged: true``.

Every outcome is checked independently of the verdict: the assignment is re-scored from the
scenario here, the published assignments are read off the wire by a session of the test's own,
and the processes are looked up in /proc.
"""

from __future__ import annotations

import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hand_agents import processes_of, start_agent, stop_agents  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.faultplan import FaultPlan, Partition, ProcessEvent
from aicbba_daemon.daemon.orchestrator import run_swarm
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[2]


def conflicts_and_feasible(scn, assignment) -> tuple[int, bool]:
    """Tasks held twice, and whether every path keeps capacity, capability and energy (computed
    here from the scenario's own fields, not with the project's scoring)."""
    held: list[str] = [t for tasks in assignment.values() for t in tasks]
    tasks_by_id = {t.id: t for t in scn.tasks}
    feasible = True
    for agent in scn.agents:
        mine = [tasks_by_id[t] for t in assignment.get(agent.id, [])]
        pts = [agent.start, *(t.position for t in mine)] + ([agent.end] if agent.end is not None else [])
        d = sum(float(np.linalg.norm(np.subtract(b, a))) for a, b in zip(pts, pts[1:]))
        feasible &= agent.capacity is None or len(mine) <= agent.capacity
        feasible &= all(agent.can_do(t) for t in mine)
        feasible &= agent.energy is None or agent.energy_per_distance * d <= agent.energy * (1 + 1e-9) + 1e-9
    return len(held) - len(set(held)), bool(feasible)


def plain_status(payload: bytes) -> dict:
    """A status as its plain map (agents send the compact form: the plain one deflated in ``x``)."""
    from aicbba_daemon.transport.wirebase import MAX_MESSAGE_BYTES, inflate

    obj = msgpack.unpackb(payload)
    return msgpack.unpackb(inflate(obj["x"], MAX_MESSAGE_BYTES)) if "x" in obj else obj


class Listener:
    """A session of the test's own on the swarm's router: every assignment and status, decoded."""

    def __init__(self, endpoint: str, swarm: str) -> None:
        self.keys = SwarmKeys(swarm)
        self.t = ZenohTransport.open(ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True))
        self.assignments: list[dict] = []
        self.statuses: dict[str, dict] = {}
        self.t.subscribe(self.keys.assignment, lambda k, p: self.assignments.append(msgpack.unpackb(p)["result"]))
        self.t.subscribe(
            self.keys.status(), lambda k, p: self.statuses.__setitem__(SwarmKeys.last_chunk(k), plain_status(p))
        )

    def close(self) -> None:
        self.t.close()


def test_orchestrator_sigkill_leaves_no_agent(tmp_path):
    """SIGKILL ``swarm run`` mid-mission (every agent has logged that it took the mission; a kill is
    still scheduled 60 s ahead): every agent it spawned exits within 5 s, found by the swarm name
    in /proc."""
    name = f"test-{secrets.token_hex(4)}"
    log = tmp_path / "run.log"
    err = open(log, "wb")
    orch = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "aicbba_cli.main",
            "swarm",
            "run",
            "--agents",
            "4",
            "--tasks",
            "12",
            "--swarm",
            name,
            "--kill",
            "a0@60",
            "--timeout",
            "90",
            "--json",
            "--verbose",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=err,
    )
    err.close()
    try:
        deadline = time.monotonic() + 60
        while len(re.findall(r"mission \S+: agent \d+ of 4", log.read_text(errors="replace"))) < 4:
            assert orch.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(0.05)
        agents = [p for p in processes_of(name) if p != orch.pid]  # the agents (and their launcher)
        assert len(agents) >= 4, "the agents never started"
        orch.send_signal(signal.SIGKILL)
        orch.wait(10)
        t0 = time.monotonic()
        while any(p in processes_of(name) for p in agents) and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        left = [p for p in agents if p in processes_of(name)]
        assert left == [], f"agents still running 5 s after the orchestrator died: {left}"
    finally:
        for pid in processes_of(name):
            os.kill(pid, signal.SIGKILL)
        if orch.poll() is None:
            orch.kill()
            orch.wait(10)


def test_partition_by_a_dead_middle_agent_exits_3_with_the_components():
    """Line topology, kill the middle agent: each side agrees on its own, which is not one
    agreement. Exit 3, ``converged`` false, the components listed, a0..a1 and a3..a4 apart."""
    scn = generate("uniform", 5, 15, seed=3)
    name = f"test-{secrets.token_hex(4)}"
    result, code = run_swarm(
        scn,
        SwarmOptions(
            heuristic="H2",
            topology="line",
            faults=FaultPlan(process=(ProcessEvent(0.5, "kill", "a2"),)),
            swarm=name,
            timeout_s=40.0,
            progress=False,
        ),
    )
    assert processes_of(name) == []
    assert code == 3, result["verdict"]
    assert not result["converged"] and not result["verdict"]["ok"] and result["verdict"]["exit_code"] == 3
    assert sorted(result["components"]) == [["a0", "a1"], ["a3", "a4"]]
    assert result["verdict"]["departed"] == ["a2"] and result["assignment"]["a2"] == []
    assert any("partitioned" in r for r in result["verdict"]["reasons"])


def test_partition_then_heal_gives_one_conflict_free_agreement():
    """``--partition a0,a1|a2,a3@0.5 --heal 2.5``: the groups release each other, then merge into
    one agreement: exit 0, no conflict (checked here), every agent present."""
    scn = generate("uniform", 4, 12, seed=4)
    name = f"test-{secrets.token_hex(4)}"
    opts = SwarmOptions(
        heuristic="H2",
        faults=FaultPlan(partitions=(Partition((("a0", "a1"), ("a2", "a3")), 0.5),), heals=(2.5,)),
        swarm=name,
        timeout_s=40.0,
        progress=False,
    )
    result, code = run_swarm(scn, opts)
    assert processes_of(name) == []
    assert code == 0, result["verdict"]
    assert conflicts_and_feasible(scn, result["assignment"]) == (0, True)
    assert result["verdict"]["silent"] == [] and result["verdict"]["departed"] == []
    assert result["metrics"]["live_agents"] == 4 and result["metrics"]["departures_seen"] > 0


def test_forged_status_never_gives_exit_0_with_conflicts():
    """A stranger puts, every 10 ms, a status for a1 with ``settled: true``, the digest and the
    (y, z) another agent reported, and ``path`` = every task. The orchestrator rejects it (the
    path is not one a1 can hold) and goes on with the real a1's statuses: exit 0, conflict-free
    and feasible, a1 not holding every task, and the forgery counted against a1."""
    scn = generate("uniform", 6, 20, seed=5)
    router, endpoint = loopback_router()
    name = f"test-{secrets.token_hex(4)}"
    keys, stop = SwarmKeys(name), threading.Event()
    seen: dict[str, dict] = {}
    forger = ZenohTransport.open(ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True))
    forger.subscribe(keys.status(), lambda k, p: seen.__setitem__(SwarmKeys.last_chunk(k), plain_status(p)))

    def forge() -> None:
        while not stop.wait(0.01):
            model = seen.get("a0")
            if model is None:
                continue
            fake = {
                **model,
                "agent": "a1",
                "index": 1,
                "settled": True,
                "quiet_ms": 5000,
                "path": list(range(scn.n_tasks)),
            }
            forger.put(keys.status("a1"), msgpack.packb(fake, use_bin_type=True))

    thread = threading.Thread(target=forge, daemon=True)
    thread.start()
    try:
        result, code = run_swarm(
            scn, SwarmOptions(heuristic="H2", swarm=name, connect=(endpoint,), timeout_s=30.0, progress=False)
        )
    finally:
        stop.set()
        thread.join(5)
        forger.close()
        router.close()
    assert processes_of(name) == []
    conflicts, feasible = conflicts_and_feasible(scn, result["assignment"])
    assert (code, conflicts, feasible) == (0, 0, True), result["verdict"]  # the forgery is rejected: no effect
    assert len(result["assignment"]["a1"]) < scn.n_tasks
    forged = result["metrics"]["suspicious"]
    assert sum(forged.get("rejected_path", {}).values()) > 0 and "a1" in forged["rejected_path"], forged


def test_silent_then_resumed_persistent_agent_gets_a_superseding_revision():
    """Persistent daemons (``--no-spawn``): SIGSTOP a1 once it reported, SIGCONT 7 s later (the
    silence timeout follows a1's observed gaps, up to three timeouts of 1.5 s),
    after the swarm published an assignment without it (silent, exit 3 pending). The orchestrator lingers and
    publishes revision 1 once a1 is back; the last published assignment (read off the wire)
    equals the agents' agreed state afterwards (their own statuses, read off the wire)."""
    scn = generate("uniform", 5, 15, seed=6)
    router, endpoint = loopback_router()
    name = f"test-{secrets.token_hex(4)}"
    procs = [start_agent(aid, name, endpoint) for aid in scn.agent_ids]
    listener = Listener(endpoint, name)
    a1 = procs[1]

    def hang_resume() -> None:
        # stop a1 as soon as it reported on this mission (its first status follows its first step,
        # statuses are sent on change): before anyone can have settled (a settlement needs
        # settle_ms of quiet), so the first result is published without it
        deadline = time.monotonic() + 20
        while "a1" not in listener.statuses and time.monotonic() < deadline:
            time.sleep(0.001)
        a1.send_signal(signal.SIGSTOP)
        time.sleep(7.0)
        a1.send_signal(signal.SIGCONT)

    try:
        opts = SwarmOptions(
            heuristic="H2", swarm=name, connect=(endpoint,), spawn=False, timeout_s=40.0, linger_s=8.0, progress=False
        )
        from aicbba_daemon.daemon.orchestrator import Swarm

        with Swarm(scn.agent_ids, opts) as sw:
            threading.Thread(target=hang_resume, daemon=True).start()
            result, code = sw.run(scn, opts)
        deadline = time.monotonic() + 10  # the agents keep reporting their state: poll for the agreement
        while True:
            agreed = {aid: [scn.task_ids[j] for j in st["path"]] for aid, st in listener.statuses.items()}
            digests = {st["digest"] for st in listener.statuses.values()}
            if (len(digests) == 1 and agreed == result["assignment"]) or time.monotonic() > deadline:
                break
            time.sleep(0.05)
    finally:
        stop_agents(procs)
        listener.close()
        router.close()
    revs = result["metrics"]["revisions"]
    assert code == 0 and result["verdict"]["revision"] >= 1, (code, revs)
    assert revs[0]["exit_code"] == 3 and any("silent: a1" in r for r in revs[0]["reasons"]), revs
    assert listener.assignments[-1]["assignment"] == result["assignment"]
    assert len(digests) == 1 and agreed == result["assignment"]
    assert conflicts_and_feasible(scn, result["assignment"]) == (0, True)


def test_a_hang_after_convergence_still_gives_exit_3_naming_the_agent():
    """``--hang a1@0.3`` with no resume, on a swarm that agrees in about 0.1 s: the run must not
    publish that early agreement as final; a1 is silent, its tasks reallocated, exit 3."""
    scn = generate("uniform", 5, 15, seed=2)
    name = f"test-{secrets.token_hex(4)}"
    result, code = run_swarm(
        scn,
        SwarmOptions(
            heuristic="H2",
            faults=FaultPlan(process=(ProcessEvent(0.3, "hang", "a1"),)),
            swarm=name,
            timeout_s=40.0,
            linger_s=0.0,
            progress=False,
        ),
    )
    assert processes_of(name) == []
    assert code == 3 and result["verdict"]["silent"] == ["a1"], result["verdict"]
    assert result["assignment"]["a1"] == [] and conflicts_and_feasible(scn, result["assignment"]) == (0, True)


def test_a_partition_after_convergence_still_gives_exit_3_with_the_groups():
    """``--partition a0,a1|a2,a3,a4@0.5`` with no heal: exit 3 and the two groups as components."""
    scn = generate("uniform", 5, 15, seed=2)
    name = f"test-{secrets.token_hex(4)}"
    opts = SwarmOptions(
        heuristic="H2",
        faults=FaultPlan(partitions=(Partition((("a0", "a1"), ("a2", "a3", "a4")), 0.5),)),
        swarm=name,
        timeout_s=40.0,
        progress=False,
    )
    result, code = run_swarm(scn, opts)
    assert processes_of(name) == []
    assert code == 3, result["verdict"]
    assert sorted(result["components"]) == [["a0", "a1"], ["a2", "a3", "a4"]]
