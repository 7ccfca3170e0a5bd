"""The agent launcher: agents forked from one warm process are still independent processes."""

from __future__ import annotations

import os
import secrets
import signal

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.orchestrator import Swarm
from aicbba_daemon.daemon.procs import AgentProcesses, Forked

pytestmark = pytest.mark.zenoh


def parent_of(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


@pytest.mark.parametrize("launcher", [True, False])
def test_each_agent_is_its_own_process_with_its_own_token(launcher, monkeypatch):
    """Both ways of starting agents: distinct pids, one liveliness token each, a converged
    mission; forked agents are the launcher's children, the launcher this process's child."""
    if not launcher:
        monkeypatch.setenv("AICBBA_NO_LAUNCHER", "1")
    scn = generate("uniform", 3, 9, seed=1)
    opts = SwarmOptions(heuristic="H2", swarm=f"test-{secrets.token_hex(4)}", timeout_s=40.0, progress=False)
    with Swarm(scn.agent_ids, opts) as sw:
        procs = sw.procs
        pids = [p.pid for p in procs.procs.values()]
        assert len(set(pids)) == 3 and os.getpid() not in pids
        assert sw.monitor.alive_ids() == set(scn.agent_ids)
        if launcher:
            assert procs.launcher is not None and all(isinstance(p, Forked) for p in procs.procs.values())
            assert {parent_of(p) for p in pids} == {procs.launcher.proc.pid}
            assert parent_of(procs.launcher.proc.pid) == os.getpid()
        else:
            assert procs.launcher is None and {parent_of(p) for p in pids} == {os.getpid()}
        result, code = sw.run(scn, opts)
        assert code == 0 and result["verdict"]["ok"]
    for pid in pids:
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"


def test_a_forked_agent_reports_its_exit_and_can_be_restarted():
    """SIGKILL a forked agent: its handle learns the exit code from the launcher; a respawn of
    the same id is a new process."""
    procs = AgentProcesses("tcp/127.0.0.1:9", f"test-{secrets.token_hex(4)}")  # nothing listens: agents wait
    try:
        first = procs.spawn("a0")
        assert first.poll() is None
        first.send_signal(signal.SIGKILL)
        assert first.wait(timeout=10) == -signal.SIGKILL
        second = procs.spawn("a0")
        assert second.pid != first.pid and second.poll() is None
    finally:
        procs.stop_all(grace_s=5.0)
    assert procs.procs["a0"].poll() is not None
