"""Test helpers: a router and agent daemons as processes started with zenoh config files (by
default the identities of ``aicbba deploy init``), and a mission driver on the orchestrator's own
session: it publishes a mission built with ``make_mission`` and reads the agents' statuses.

Every process started here is stopped here, by pid; every session is closed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aicbba_daemon.core.model import Scenario
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.monitor import Snapshot, SwarmMonitor
from aicbba_daemon.daemon.orchestrator import make_mission
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.wire import encode_mission
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def open_client(opts: ZenohOptions, wait_s: float = 20.0) -> ZenohTransport:
    """A client session, retried until ``wait_s`` passes (the router may still be starting)."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return ZenohTransport.open(opts)
        except ConnectionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def until_heard(heard: list, item: tuple[str, bytes], put: Callable[[], None], timeout_s: float = 30.0) -> None:
    """Call ``put`` every 50 ms until ``item`` is in ``heard`` (a subscriber's list): a new
    subscription takes a moment to reach the routers, and what is put before that is lost."""
    deadline = time.monotonic() + timeout_s
    while item not in heard:
        assert time.monotonic() < deadline, f"never heard {item!r}"
        put()
        time.sleep(0.05)


def heard_after(attacker: ZenohTransport, heard: list, key: str, puts: Callable[[], None]) -> None:
    """Once ``heard`` hears ``key`` from ``attacker`` (the subscription is live): ``puts()``, then a
    closing put on ``key`` that is waited for. One session's puts arrive in order, so everything
    ``puts()`` sent that the routers let through has arrived once the closing put has."""
    until_heard(heard, (key, b"marker-from-a1"), lambda: attacker.put(key, b"marker-from-a1"))
    puts()
    until_heard(heard, (key, b"closing-from-a1"), lambda: attacker.put(key, b"closing-from-a1"))


@dataclass
class Mission:
    """What one driven mission gave: converged?, time to converge (s), assignment, last snapshot."""

    converged: bool
    time_to_converge_s: float | None
    assignment: dict[str, list[str]]
    snapshot: Snapshot


class Processes:
    """Processes started by a test; :meth:`stop_all` ends each by its pid (TERM, then KILL)."""

    def __init__(self, logdir: Path) -> None:
        self.logdir, self.procs = logdir, {}

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen:
        log = open(self.logdir / f"{name}.log", "ab")
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=ENV, cwd=str(ROOT))
        finally:
            log.close()
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        path = self.logdir / f"{name}.log"
        return path.read_text(errors="replace")[-2000:] if path.exists() else ""

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def start_listening(
    procs: Processes, name: str, cmd: Callable[[str], list[str]], scheme: str = "tcp", timeout_s: float = 60.0
) -> str:
    """Start ``cmd(endpoint)`` (a router) on a free loopback port until its log says it listens.

    Another process may take the port between :func:`free_port` and the router's bind; the router
    then exits, and it is started again on another port (up to 5 times). The endpoint.
    """
    for _ in range(5):
        endpoint = f"{scheme}/127.0.0.1:{free_port()}"
        proc = procs.start(name, cmd(endpoint))
        deadline = time.monotonic() + timeout_s
        while proc.poll() is None:
            if " listening on " in procs.log(name):
                return endpoint
            assert time.monotonic() < deadline, f"{name} did not listen within {timeout_s} s: {procs.log(name)}"
            time.sleep(0.02)
    raise AssertionError(f"{name} exited 5 times: {procs.log(name)}")


def router_cmd(flags: list[str]) -> list[str]:
    return [sys.executable, "-m", "aicbba_cli.main", "router", *flags]


def agent_cmd(aid: str, swarm: str, flags: list[str]) -> list[str]:
    return [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", aid, "--swarm", swarm, *flags]


class Driver:
    """The orchestrator side of one swarm: a monitor and the mission queryable on ``transport``."""

    def __init__(self, transport: ZenohTransport, swarm: str, agent_ids: tuple[str, ...]) -> None:
        self.transport, self.keys, self.agent_ids = transport, SwarmKeys(swarm), agent_ids
        self.monitor = SwarmMonitor(transport, self.keys, agent_ids)
        self.payload: bytes | None = None
        transport.serve(self.keys.mission, lambda: self.payload)

    def wait_alive(self, timeout_s: float = 60.0, procs: Processes | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        while set(self.agent_ids) - self.monitor.alive_ids():
            dead = [n for n, p in (procs.procs.items() if procs else ()) if p.poll() is not None]
            assert not dead, f"{dead[0]} exited: {procs.log(dead[0])}"
            assert time.monotonic() < deadline, f"not alive: {set(self.agent_ids) - self.monitor.alive_ids()}"
            time.sleep(0.02)

    def publish(self, scn: Scenario, opts: SwarmOptions) -> float:
        """Publish a new mission of ``scn``; the monitor's time of publication."""
        mission = make_mission(scn, opts)
        self.payload = encode_mission(mission)
        self.monitor.begin(scn, mission)
        self.scn, self.t_publish = scn, self.monitor.clock()
        self.transport.put(self.keys.mission, self.payload)
        return self.t_publish

    def wait(self, until: Callable[[Snapshot], bool] | None = None, timeout_s: float = 60.0) -> Mission:
        """Poll until the snapshot converges with every agent that holds a token live (and ``until``
        holds) or ``timeout_s`` passes. A daemon slow to speak after its token appeared is silent
        for a moment, and the others agree without it first: the tests compare with the whole
        swarm's assignment."""
        deadline = time.monotonic() + timeout_s
        while True:
            snap = self.monitor.snapshot()
            if snap.converged and not snap.silent and (until is None or until(snap)):
                break
            if time.monotonic() > deadline:
                return Mission(False, None, self.assignment(snap), snap)
            time.sleep(0.01)
        self.monitor.refresh(1.0)  # statuses are sent on change: ask for the current counters
        fresh = self.monitor.snapshot()
        snap = fresh if fresh.state_key == snap.state_key else snap
        t = None if snap.converged_at is None else max(0.0, snap.converged_at - self.t_publish)
        return Mission(True, t, self.assignment(snap), snap)

    def run(self, scn: Scenario, opts: SwarmOptions, timeout_s: float = 60.0) -> Mission:
        self.publish(scn, opts)
        return self.wait(timeout_s=timeout_s)

    def assignment(self, snap: Snapshot) -> dict[str, list[str]]:
        """Each live agent's reported path, as task ids."""
        out: dict[str, list[str]] = {}
        for i in sorted(snap.live):
            if i in snap.statuses:
                st = snap.statuses[i][0]
                out[self.scn.agent_ids[i]] = [self.scn.task_ids[j] for j in st.path]
        return out

    def mission_ids(self) -> set[str]:
        return {st.mission_id for st, _ in self.monitor.snapshot().statuses.values()}


def options(**kw: Any) -> SwarmOptions:
    """Swarm options for driven missions (H2: DMG bids, so the result equals in-process CBBA)."""
    kw.setdefault("heuristic", "H2")
    return SwarmOptions(**kw)
