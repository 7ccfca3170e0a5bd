"""Issue 17, item 1: an insider, agent a1's daemon run with a1's certificate, forges other
agents' stamps in its own well-formed bids, on a real swarm behind ``deploy init``'s mutual TLS
and access control.

It used to split the swarm (the victims' stamps went past the wire's range, so every agent
refused their bids, and the counters blamed the victims). Now the bids are refused whole,
counted against a1, the swarm converges to the in-process assignment, and no honest bid is
refused.
"""

from __future__ import annotations

import secrets
import sys
import time
from pathlib import Path

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.report import suspicious_traffic
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.solve import solve

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 4, 12, seed=3)
IDS = list(SCN.agent_ids)
INSIDER = ["-m", "aicbba_daemon.experiments.insider"]
NAMED = ("agents_forged_stamp",)


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """A router with router.json5, the honest agents a0, a2, a3, the orchestrator's session."""
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions

    d = tmp_path_factory.mktemp("ids")
    swarm = f"ins-{secrets.token_hex(3)}"
    ep = f"tls/127.0.0.1:{free_port()}"
    init(IDS, ep, d, swarm=swarm)
    procs = Processes(d)
    transport = None
    try:
        procs.start("router", router_cmd(["-c", str(d / "router.json5")]))
        transport = open_client(ZenohOptions(config=str(d / "orchestrator.json5")))
        driver = Driver(transport, swarm, tuple(IDS))
        for aid in IDS:
            if aid != "a1":
                procs.start(aid, agent_cmd(aid, swarm, ["-c", str(d / f"{aid}.json5")]))
        yield driver, procs, d, swarm
    finally:
        procs.stop_all()
        if transport is not None:
            transport.close()


def insider_cmd(d: Path, swarm: str, variant: str, count: int) -> list[str]:
    entry = agent_cmd("a1", swarm, ["-c", str(d / "a1.json5")])[3:]  # the flags after "-m module"
    return [sys.executable, *INSIDER, variant, str(count), "0,2,3", "--", *entry]


def wait_for(cond, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def run_attack(secure, variant: str, count: int):
    """One mission with a1's daemon forging its first ``count`` bids; the result and what was refused."""
    driver, procs, d, swarm = secure
    name = f"a1-{variant}"
    proc = procs.start(name, insider_cmd(d, swarm, variant, count))
    try:
        driver.wait_alive(60, procs)
        result = driver.run(SCN, options(), timeout_s=30)

        # the forgeries may outlive the convergence (a ramp): until a1 is named, or 15 s
        def named() -> bool:  # statuses are sent on change: ask for the current counters
            driver.monitor.refresh(0.5)
            return any(set(suspicious_traffic(driver.monitor, SCN).get(k, {})) - {"total"} for k in NAMED)

        wait_for(named, 15)
        return result, suspicious_traffic(driver.monitor, SCN)
    finally:
        proc.terminate()
        proc.wait(10)
        del procs.procs[name]
        wait_for(lambda: "a1" not in driver.monitor.alive_ids(), 10)


@pytest.mark.parametrize(("variant", "count"), [("one_max", 5), ("all_under_max", 5), ("ramp", 60)])
def test_an_insider_forging_stamps_is_refused_and_named(secure, variant, count):
    """a1 sends its first bids with a0's (or every other agent's) stamp at or just under 2**53,
    or ramping ahead of the victims' clocks: the swarm converges to the in-process assignment,
    a1 is the only agent named (``forged_stamp/a1``), and no other traffic
    is refused or invalid."""
    result, sus = run_attack(secure, variant, count)
    snap = result.snapshot
    assert result.converged, (snap, sus)
    assert result.assignment == solve(SCN, "cbba", "H2").assignment, (snap.live, snap.silent, snap.departed)
    named = {k for kind in NAMED for k in sus.get(kind, {})}
    assert named - {"total"} == {"a1"}, sus
    assert not {k for k in sus if k not in (*NAMED, "stale_mission")}, sus  # a previous mission's: not a warning
