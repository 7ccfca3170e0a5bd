"""Issue 22.4, ``swarm run --no-spawn`` against agents started by hand behind ``aicbba deploy init``'s
mutual TLS and access control on loopback: the default swarm name is the agents' default, a wrong
name lists the live ones, no router is refused at once, and a wrong identity (the router drops
its mission) says the mission was not accepted rather than calling every agent silent."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import ENV, ROOT, Driver, Processes, open_client, router_cmd

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 3, 6, seed=5)
IDS = list(SCN.agent_ids)


@pytest.fixture(scope="module")
def hand_started(tmp_path_factory):
    """A router with router.json5 and three agents started by hand WITHOUT --swarm (so in swarm
    ``default``), each with its own identity; the identities allow any swarm name."""
    d = tmp_path_factory.mktemp("nospawn")
    init(IDS, f"tls/127.0.0.1:{free_port()}", d)
    procs = Processes(d)
    watcher = None
    try:
        procs.start("router", router_cmd(["-c", str(d / "router.json5")]))
        watcher = open_client(ZenohOptions(config=str(d / "orchestrator.json5")))
        driver = Driver(watcher, "default", tuple(IDS))
        for aid in IDS:
            cmd = [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", aid, "-c", str(d / f"{aid}.json5")]
            procs.start(aid, cmd)
        driver.wait_alive(60, procs)
        (d / "scn.json").write_text(SCN.dumps())
        yield d
    finally:
        if watcher is not None:
            watcher.close()
        procs.stop_all()


def _swarm_run(d, *flags: str, timeout: float = 120) -> tuple[int, str, str, float]:
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", "swarm", "run", str(d / "scn.json"), "--no-spawn", *flags],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        cwd=str(ROOT),
    )
    return res.returncode, res.stdout, res.stderr, time.monotonic() - t0


def test_without_swarm_the_orchestrator_finds_agents_started_without_swarm(hand_started) -> None:
    code, out, err, _ = _swarm_run(hand_started, "-c", str(hand_started / "orchestrator.json5"), "--json")
    assert code == 0, err[-2000:]
    result = json.loads(out)
    assert result["swarm"] == "default" and result["converged"]


def test_a_wrong_swarm_name_lists_the_live_swarms(hand_started) -> None:
    flags = ("-c", str(hand_started / "orchestrator.json5"), "--swarm", "elsewhere", "--startup-timeout", "2")
    code, _, err, _ = _swarm_run(hand_started, *flags)
    assert code == 1
    line = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert line.startswith("error: startup: agents not alive after 2 s") and "live in swarm default" in line, err


def test_no_router_given_is_refused_at_once(hand_started) -> None:
    code, _, err, took = _swarm_run(hand_started, "--startup-timeout", "20")
    assert code == 2 and took < 15
    (line,) = [ln for ln in err.splitlines() if ln.strip()]
    assert line.startswith("error: --no-spawn: ") and "-e/--connect" in line and "-c/--config" in line


def test_an_agents_identity_as_orchestrator_says_the_mission_was_not_accepted(hand_started) -> None:
    flags = ("-c", str(hand_started / "a0.json5"), "--timeout", "3", "--json")
    code, out, err, _ = _swarm_run(hand_started, *flags)
    assert code == 1, err[-2000:]
    verdict = json.loads(out)["verdict"]
    assert verdict["silent"] == [] and any(r.startswith("mission not accepted") for r in verdict["reasons"]), verdict
    assert "orchestrator.json5" in err and "mission not accepted" in err
