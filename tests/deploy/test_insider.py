"""Issue 17, item 1: an insider with a1's certificate forges other agents' stamps in its own
well-formed bids, on a real swarm behind ``deploy init``'s mutual TLS and access control.

It used to split the swarm (the victims' stamps went past the wire's range, so every agent
refused their bids, and the counters blamed the victims). Now the bid is refused whole, counted
against a1, the swarm converges to the in-process assignment, and no honest bid is refused.
"""

from __future__ import annotations

import secrets
import time

import pytest

from aicbba_daemon.algorithms.solve import solve
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.report import suspicious_traffic
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd
from .insider import Insider

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 4, 12, seed=3)
IDS = list(SCN.agent_ids)


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """A router with router.json5, the four agents, the orchestrator's session, a1's insider session."""
    d = tmp_path_factory.mktemp("ids")
    swarm = f"ins-{secrets.token_hex(3)}"
    ep = f"tls/127.0.0.1:{free_port()}"
    init(IDS, ep, d, swarm=swarm)
    procs = Processes(d)
    sessions = []
    try:
        procs.start("router", router_cmd(["-c", str(d / "router.json5")]))
        sessions.append(open_client(ZenohOptions(config=str(d / "orchestrator.json5"))))
        driver = Driver(sessions[0], swarm, tuple(IDS))
        for aid in IDS:
            procs.start(aid, agent_cmd(aid, swarm, ["-c", str(d / f"{aid}.json5")]))
        driver.wait_alive(60, procs)
        sessions.append(open_client(ZenohOptions(config=str(d / "a1.json5"))))
        yield driver, sessions[1], swarm
    finally:
        procs.stop_all()
        for s in sessions:
            s.close()


def driver_of(secure) -> Driver:
    return secure[0]


def wait_for(cond, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    time.sleep(0.5)  # the last forgeries' statuses
    return True


def run_attack(secure, variant: str, count: int) -> tuple:
    """One mission with a1's insider forging ``count`` of a1's bids (it stops at the next attack)."""
    driver, session, swarm = secure
    insider = Insider(session, swarm, "a1", 1, [0, 2, 3], variant, count)
    result = driver.run(SCN, options(), timeout_s=30)
    return result, suspicious_traffic(driver.monitor, SCN), insider


@pytest.mark.parametrize(("variant", "count"), [("one_max", 5), ("all_under_max", 5), ("ramp", 60)])
def test_an_insider_forging_stamps_is_refused_and_named(secure, variant, count):
    """a1 re-puts real bids of its own with a0's (or every other agent's) stamp at or just under
    2**53, or ramping ahead of the victims' clocks: the swarm converges to the in-process
    assignment, a1 is the only agent named (``forged_stamp/a1``, ``stamp_ahead/a1``), and no
    other traffic is refused or invalid."""
    result, sus, insider = run_attack(secure, variant, count)
    assert insider.sent >= 1
    assert result.converged, (result.snapshot, sus)
    assert result.assignment == solve(SCN, "cbba", "H2")["assignment"]
    if variant == "ramp":  # the forgeries outlive the convergence: wait for the last of them
        assert wait_for(lambda: insider.left <= 0, 30)
        sus = suspicious_traffic(driver_of(secure).monitor, SCN)
    named = {k for kind in ("agents_forged_stamp", "agents_stamp_ahead") for k in sus.get(kind, {})}
    assert named - {"total"} == {"a1"}, sus
    assert not {k for k in sus if k not in ("agents_forged_stamp", "agents_stamp_ahead")}, sus
