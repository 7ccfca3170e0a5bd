"""Issue 17, item 2: two daemons with one id. The second refuses to start (exit 2, one line: the
id is already live in that swarm); of two started at the same instant, exactly one runs on: the
other is refused at its start or, when both passed that question, by the twin checks after it
(the larger nonce exits 2, docs/protocol.md "One daemon per id").

Real daemons on a loopback router (multicast off); every process is stopped by its pid."""

from __future__ import annotations

import os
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


def lines_of(p: subprocess.Popen) -> list[str]:
    _, err = p.communicate(timeout=10)
    return [ln for ln in err.decode().splitlines() if ln.strip()]


#: The daemon's entry with its start question forced to answer "not held" (as when two daemons
#: ask at the same instant), so the twin checks must decide.
RACED = (
    "import sys; from aicbba_daemon.daemon.fence import Fence; "
    "Fence.taken = lambda self: False; "
    "from aicbba_daemon.daemon.entry import main; sys.exit(main(sys.argv[1:]))"
)


def start_twin(name: str, ep: str, raced: bool, *extra: str) -> subprocess.Popen:
    if not raced:
        return start_agent("a0", name, ep, *extra, stderr=subprocess.PIPE)
    cmd = [sys.executable, "-c", RACED, "--id", "a0", "--swarm", name, "-m", "client", "-e", ep]
    cmd += ["--no-multicast-scouting", *extra]
    return subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE)


@pytest.mark.parametrize(("order", "raced"), [("A then B", False), ("A then B", True), ("B then A", True)])
def test_two_daemons_started_at_the_same_instant_leave_exactly_one(swarm, tmp_path, order, raced):
    """A and B (``--id a0``; B prints its plans as JSON) start within milliseconds: exactly one
    exits 2 with one line (refused at its start, or, when both passed that question, by the twin
    checks: forced in the raced runs, in both orders), the other runs on holding ``alive/a0``
    (never withdrawn), and the mission that follows converges with no ``twin_bid`` warning."""
    ep, name, own, alive, procs = swarm
    seen: list[bool] = []
    own.watch_tokens(SwarmKeys(name).alive("a0"), lambda k, up: seen.append(up))
    flags = {"A": (), "B": ("--json",)}
    twins = {}
    for label in order.split(" then "):
        twins[label] = start_twin(name, ep, raced, *flags[label])
        procs.append(twins[label])
    procs.append(start_agent("a1", name, ep))
    assert wait_until(lambda: any(k.endswith("/alive/a1") for k in alive), 30)
    assert wait_until(lambda: any(k.endswith("/alive/a0") for k in alive), 30)
    # the last twin check is 1.5 s after the token: one of them exits by then
    assert wait_until(lambda: any(p.poll() is not None for p in twins.values()), 20), "both twins run on"
    (loser,) = [label for label, p in twins.items() if p.poll() is not None]
    (winner,) = set(twins) - {loser}
    lines = lines_of(twins[loser])
    assert twins[loser].returncode == 2 and len(lines) == 1, lines
    assert lines[0].startswith("error: --id: agent 'a0' is already live in swarm") and name in lines[0]
    if raced:
        assert "same time" in lines[0], lines
    assert twins[winner].poll() is None and seen and False not in seen
    f = tmp_path / "s.json"
    f.write_text(generate("uniform", 2, 6, seed=1).dumps())
    cmd = [sys.executable, "-m", "cli.main", "swarm", "run", str(f), "--no-spawn", "-e", ep]
    cmd += ["--no-multicast-scouting", "--swarm", name, "--json", "--timeout", "20"]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "agents_twin_bid" not in run.stderr, run.stderr[-800:]
    assert twins[winner].poll() is None and seen and False not in seen
    how = "by the twin checks" if "same time" in lines[0] else "at its start"
    print(f"{order}{' (raced)' if raced else ''}: {loser} exited 2 {how}, {winner} runs on")


@pytest.mark.parametrize(("first_nonce", "fenced"), [("f" * 16, "first"), ("0" * 16, "second")])
def test_twins_that_both_passed_the_start_question_are_fenced_by_nonce(swarm, first_nonce, fenced):
    """The race itself, forced: the second daemon's question at its start answers "not held" (as
    when both ask at the same instant), so both declare ``alive/a0``. The twin checks stop
    exactly the one with the larger nonce, whether it started first or second; the other runs
    on and ``alive/a0`` stays up after the loser's session closes."""
    from aicbba_daemon.daemon.agent import AgentDaemon
    from aicbba_daemon.daemon.config import AgentConfig

    ep, name, own, alive, _ = swarm
    opts = ZenohOptions(connect=(ep,), no_multicast_scouting=True)
    seen: list[bool] = []  # what a watcher of alive/a0 is told: never that a0 went (a repeated PUT is seen)
    own.watch_tokens(SwarmKeys(name).alive("a0"), lambda k, up: seen.append(up))
    daemons = {}
    try:
        for label, nonce in (("first", first_nonce), ("second", "8" * 16)):
            t = ZenohTransport.open(opts)
            d = daemons[label] = AgentDaemon(AgentConfig(id="a0", swarm=name), t)
            d.fence.nonce = nonce
            if label == "second":
                d.fence.taken = lambda: False  # type: ignore[method-assign]
            d.start()
        assert wait_until(lambda: any(d.stop.is_set() for d in daemons.values()), 10), "nobody was fenced"
        assert [label for label, d in daemons.items() if d.stop.is_set()] == [fenced]
        assert "already live in swarm" in str(daemons[fenced].twin) and "same time" in str(daemons[fenced].twin)
        survivor = daemons["second" if fenced == "first" else "first"]
        both = {survivor.fence.nonce, daemons[fenced].fence.nonce}
        assert survivor.twin is None and survivor.fence.holders() == both
        daemons[fenced].transport.close()
        assert wait_until(lambda: survivor.fence.holders() == {survivor.fence.nonce}, 10)
        # a query just after the loser's close may miss the key once (seen: 1 in about 10 runs)
        assert wait_until(lambda: own.token_live(SwarmKeys(name).alive("a0"), 1.0), 5)
        assert seen and False not in seen and any(k.endswith("/alive/a0") for k in alive)
    finally:
        for d in daemons.values():
            d.stop.set()
            d.transport.close()
