"""Issue 17, item 2: two daemons with one id. The second refuses to start (exit 2, one line: the
id is already live in that swarm); of two started at once, one almost always finds the other
(each asks after a random wait), and when both run the mission names the id (``twin_bid``).

Real daemons on a loopback router (multicast off); every process is stopped by its pid."""

from __future__ import annotations

import secrets
import subprocess
import sys
import time

import pytest
from hand_agents import ROOT, start_agent, stop_agents  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

pytestmark = pytest.mark.zenoh


def wait_until(cond, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture
def swarm():
    """A loopback router, a session of the test's own on it watching ``alive/*``, the swarm name."""
    router, ep = loopback_router()
    name = f"dup-{secrets.token_hex(3)}"
    keys = SwarmKeys(name)
    own = ZenohTransport.open(ZenohOptions(connect=(ep,), no_multicast_scouting=True))
    alive: set[str] = set()
    own.watch_tokens(keys.alive(), lambda k, up: alive.add(k) if up else alive.discard(k))
    procs: list[subprocess.Popen] = []
    try:
        yield ep, name, own, alive, procs
    finally:
        stop_agents(procs)
        own.close()
        router.close()


def test_a_second_daemon_of_a_live_id_refuses_to_start(swarm):
    ep, name, _, alive, procs = swarm
    first = start_agent("a0", name, ep)
    procs.append(first)
    assert wait_until(lambda: any(k.endswith("/alive/a0") for k in alive), 30), "a0 never came up"
    second = start_agent("a0", name, ep, stderr=subprocess.PIPE)
    procs.append(second)
    _, err = second.communicate(timeout=60)
    lines = [ln for ln in err.decode().splitlines() if ln.strip()]
    assert second.returncode == 2 and len(lines) == 1, err
    assert "already live" in lines[0] and "'a0'" in lines[0] and name in lines[0]
    assert first.poll() is None  # the first runs on


def test_two_daemons_started_at_once_are_refused_or_named(swarm, tmp_path):
    """Both start together. Each waits a random moment before asking for the id, so one of them
    almost always finds the other's token (exit 2, one line). If both run, the mission that
    follows names the id: each daemon counts the other's bids on its own key (``twin_bid``),
    and ``swarm run`` prints the warning ``agents_twin_bid a0``."""
    ep, name, own, alive, procs = swarm
    twins = [start_agent("a0", name, ep, stderr=subprocess.PIPE) for _ in range(2)]
    procs += twins
    procs.append(start_agent("a1", name, ep))
    assert wait_until(lambda: any(k.endswith("/alive/a1") for k in alive), 30)
    assert wait_until(lambda: any(k.endswith("/alive/a0") for k in alive), 30)
    wait_until(lambda: any(p.poll() is not None for p in twins), 5)  # a refusal takes a query's time
    refused = [p for p in twins if p.poll() is not None]
    for p in refused:
        _, err = p.communicate(timeout=10)
        lines = [ln for ln in err.decode().splitlines() if ln.strip()]
        assert p.returncode == 2 and len(lines) == 1 and "already live" in lines[0], err
    f = tmp_path / "s.json"
    f.write_text(generate("uniform", 2, 6, seed=1).dumps())
    cmd = [sys.executable, "-m", "cli.main", "swarm", "run", str(f), "--no-spawn", "-e", ep]
    cmd += ["--no-multicast-scouting", "--swarm", name, "--json", "--timeout", "20"]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    warned = "agents_twin_bid a0" in run.stderr
    if refused:
        assert len(refused) == 1 and not warned, run.stderr[-800:]
    else:
        assert warned, run.stderr[-800:]
    print(f"refused at start: {len(refused)}; twin named by the mission: {warned}")
