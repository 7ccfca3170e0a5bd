"""Agent daemons' resident memory over mutual TLS (the files of ``aicbba deploy init``) and plain
TCP, held as growth over each agent's own baseline: its VmRSS once its first mission of the
largest allowed size (700 tasks) has converged. A flood of junk on the mission key (250 KiB
payloads the agents copy and refuse, 32 MiB ones zenoh must drop) and two more 700-task missions
keep every agent under :data:`PEAK_KB` (its baseline included), and leave it within :data:`GROWTH_KB` of it.
With zenoh's defaults (shared memory on under a config file, 1 GiB reassembled messages) both
transports fail here (docs/daemon.md, "Memory"; ``benchmarks/bench_memory.py`` gives figures).
"""

from __future__ import annotations

import os
import secrets
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.wire import MAX_MISSION_TASKS
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd

pytestmark = pytest.mark.zenoh
SCNS = [generate("uniform", 3, MAX_MISSION_TASKS, seed=s) for s in range(3)]
IDS = list(SCNS[0].agent_ids)
#: What a settled agent may keep over its baseline after the flood and two more missions (measured:
#: under 1 MB; zenoh's shared-memory pools are 16 MB each, a reassembled 32 MiB junk put 32 MB).
GROWTH_KB = 6 * 1024
#: The most an agent may hold meanwhile, its baseline included (measured on Python 3.10: baselines
#: of 57-60 MB, peaks 5-16 MB above them with the event keys read through a ring of 16 samples,
#: 12-69 MB with zenoh's unbounded queue, once 98 MB in CI; zenoh's defaults gave 145 MB before the
#: flood).
PEAK_KB = 100 * 1024


def vm_rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS"))


class Peaks(threading.Thread):
    """Each pid's largest VmRSS, sampled every 20 ms until :meth:`stop`."""

    def __init__(self, pids: list[int]) -> None:
        super().__init__(daemon=True)
        self.pids, self.peak, self.halt = pids, dict.fromkeys(pids, 0), threading.Event()
        self.start()

    def run(self) -> None:
        while not self.halt.wait(0.02):
            for pid in self.pids:
                self.peak[pid] = max(self.peak[pid], vm_rss_kb(pid))

    def stop(self) -> dict[int, int]:
        self.halt.set()
        self.join(5)
        return self.peak


def settled_kb(pids: list[int], window_s: float = 1.5) -> dict[int, int]:
    """Each pid's smallest VmRSS over ``window_s`` (the agents give free heap back every second)."""
    low = {pid: vm_rss_kb(pid) for pid in pids}
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
        low = {pid: min(low[pid], vm_rss_kb(pid)) for pid in pids}
    return low


def within(pids: list[int], base: dict[int, int], limit_kb: int, timeout_s: float = 6.0) -> dict[int, int]:
    """Poll until every pid is within ``limit_kb`` of its ``base`` (or ``timeout_s``): the growths."""
    deadline = time.monotonic() + timeout_s
    while True:
        growth = {pid: vm_rss_kb(pid) - base[pid] for pid in pids}
        if max(growth.values()) <= limit_kb or time.monotonic() > deadline:
            return growth
        time.sleep(0.05)


@contextmanager
def swarm(kind: str, d: Path) -> Iterator[tuple[Driver, list[int], ZenohOptions]]:
    """A router, the three agents and the orchestrator's session, over ``tls`` (deploy init's
    identities and access control) or ``tcp``; all stopped and closed on exit."""
    name, ep = f"mem-{secrets.token_hex(3)}", f"{kind}/127.0.0.1:{free_port()}"
    if kind == "tls":
        init(IDS, ep, d, swarm=name)
        router = ["-c", str(d / "router.json5")]
        flags = {i: ["-c", str(d / f"{i}.json5")] for i in IDS}
        orch = ZenohOptions(config=str(d / "orchestrator.json5"))
    else:
        router = ["-l", ep, "--no-multicast-scouting"]
        flags = {i: ["-e", ep, "--no-multicast-scouting"] for i in IDS}
        orch = ZenohOptions(connect=(ep,), no_multicast_scouting=True)
    procs, transport = Processes(d), None
    try:
        procs.start("router", router_cmd(router))
        transport = open_client(orch)
        driver = Driver(transport, name, tuple(IDS))
        agents = [procs.start(i, agent_cmd(i, name, flags[i])) for i in IDS]
        driver.wait_alive(30, procs)
        yield driver, [p.pid for p in agents], orch
    finally:
        procs.stop_all()
        if transport is not None:
            transport.close()


def junk(opts: ZenohOptions, key: str) -> int:
    """Noise on ``key`` from a session of its own (the orchestrator's identity over TLS: the access
    control lets it put there): 250 KiB puts for 1 s (under the mission cap: copied, refused), then
    four of 32 MiB (over zenoh's 2 MiB bound: dropped before any agent); the count. The session is
    closed (its queue flushed) before the next mission is published."""
    session = open_client(opts)
    try:
        sent, deadline = 0, time.monotonic() + 1.0
        noise = os.urandom(250 * 1024)
        while time.monotonic() < deadline:
            session.put(key, noise)
            sent += 1
        big = os.urandom(32 * 1024 * 1024)
        for _ in range(4):
            session.put(key, big)
    finally:
        session.close()
    return sent + 4


@pytest.mark.parametrize("kind", ["tls", "tcp"])
def test_agents_return_to_their_baseline_after_junk_and_missions(kind, tmp_path, record_property):
    """3 agents x 700 tasks: baseline after the first converged mission; then the junk flood and two
    more missions (each converges); every agent stays under 100 MB meanwhile and settles back
    within 6 MB of its baseline."""
    with swarm(kind, tmp_path) as (driver, pids, orch):
        assert driver.run(SCNS[0], options(), timeout_s=45).converged
        base = settled_kb(pids)
        peaks = Peaks(pids)
        puts = junk(orch, driver.keys.mission)
        runs = [driver.run(scn, options(), timeout_s=45) for scn in SCNS[1:]]
        peak = peaks.stop()
        growth = within(pids, base, GROWTH_KB)
        figures = {
            "baseline_kb": [base[p] for p in pids],
            "peak_growth_kb": [peak[p] - base[p] for p in pids],
            "growth_kb": [growth[p] for p in pids],
            "junk_puts": puts,
        }
        for key, value in figures.items():
            record_property(f"{kind}_{key}", value)
        print(f"\n{kind}: {figures}")
        assert all(r.converged for r in runs), [r.converged for r in runs]
        assert max(peak[p] for p in pids) <= PEAK_KB, figures
        assert max(figures["growth_kb"]) <= GROWTH_KB, figures
