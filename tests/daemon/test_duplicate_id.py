"""Issue 17, item 2: two daemons with one id. The second refuses to start (exit 2, one line: the
id is already live in that swarm); two started at once find each other's bids on their own key
when a mission runs and stop (exit 2), so the id's tasks are never planned twice.

Real daemons on a loopback router (multicast off); every process is stopped by its pid."""

from __future__ import annotations

import secrets
import subprocess
import time

import pytest
from hand_agents import start_agent, stop_agents  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.orchestrator import make_mission
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.wire import encode_mission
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


def test_two_daemons_started_at_once_do_not_both_run_a_mission(swarm):
    """Both start together (both may find the id free); a mission with a0 and a1 follows: at most
    one a0 is left running, and each one that stopped said why in one line and exited 2."""
    ep, name, own, alive, procs = swarm
    twins = [start_agent("a0", name, ep, stderr=subprocess.PIPE) for _ in range(2)]
    procs += twins
    procs.append(start_agent("a1", name, ep))
    assert wait_until(lambda: any(k.endswith("/alive/a1") for k in alive), 30)
    assert wait_until(
        lambda: any(k.endswith("/alive/a0") for k in alive) or all(p.poll() is not None for p in twins), 30
    )
    mission = make_mission(generate("uniform", 2, 6, seed=1), SwarmOptions(heuristic="H2"))
    payload = encode_mission(mission)
    keys = SwarmKeys(name)
    own.serve(keys.mission, lambda: payload)
    own.put(keys.mission, payload)
    assert wait_until(lambda: sum(p.poll() is None for p in twins) <= 1, 30), "both a0 daemons still run"
    for p in twins:
        if p.poll() is None:
            continue
        _, err = p.communicate(timeout=10)
        lines = [ln for ln in err.decode().splitlines() if ln.strip()]
        assert p.returncode == 2 and len(lines) == 1 and "'a0'" in lines[0], err
