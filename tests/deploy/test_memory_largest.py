"""The largest mission the caps allow (256 agents x 700 tasks) through one agent daemon, over
mutual TLS (the files of ``aicbba deploy init``, access control on) and plain TCP: the run of
``benchmarks/bench_memory_largest.py`` (5 s of the 255 neighbours' bids, its figures 3 s after),
held as growth over the agent's own idle baseline. Measured on Python 3.10 and 3.11 (idle 47-51
MB): peaks 19-20 MB over the baseline, back within 5-6 MB of it once a small mission replaced the
large one; over TLS as over TCP.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from aicbba_daemon.transport.wire import MAX_MISSION_AGENTS, MAX_MISSION_TASKS

from .driver import ENV, ROOT

pytestmark = pytest.mark.zenoh
BENCH = ROOT / "benchmarks" / "bench_memory_largest.py"
SECONDS = 5
#: The most the agent may grow over its idle baseline through the mission (measured: 19-20 MB).
PEAK_GROWTH_MB = 40.0
#: The most it may keep over its baseline once a small mission replaced the large one (issue bound).
RETURN_MB = 10.0
#: The most it may hold at any time, its baseline included.
PEAK_MB = 100.0


@pytest.mark.parametrize("kind", ["tls", "tcp"])
def test_an_agent_through_the_largest_mission_stays_bounded_and_returns_to_its_baseline(kind, record_property):
    """256 x 700: the agent steps on 255 neighbours' bids once a period for 5 s, stays within 40 MB
    of its idle baseline (and under 100 MB), and is back within 10 MB of it after a 1 x 5 mission."""
    cmd = [sys.executable, str(BENCH), "--json", "--seconds", str(SECONDS), "--settle", "3"]
    run = subprocess.run(
        [*cmd, *(["--tls"] if kind == "tls" else [])],
        capture_output=True,
        text=True,
        timeout=120,
        env=ENV,
        cwd=str(ROOT),
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout)
    for key, value in out.items():
        record_property(f"{kind}_{key}", value)
    print(f"\n{kind}: {out}")
    assert out["mission"] == f"{MAX_MISSION_AGENTS} x {MAX_MISSION_TASKS}"
    assert out["agent_alive_at_the_end"], out
    sent = SECONDS * (MAX_MISSION_AGENTS - 1)
    agent = out["agent"]
    assert agent is not None and agent["invalid"] == 0, out
    # the work was done: every bid read, or coalesced unread into its sender's newer one (the inbox
    # keeps the newest bid per sender: an agent slower than the traffic reads the newest)
    handled = agent["bids_received"] + agent.get("superseded", 0)
    assert handled >= 0.8 * sent and agent["delivered"] >= 0.8 * agent["bids_received"], out
    assert out["peak_mb"] - out["idle_mb"] <= PEAK_GROWTH_MB, out
    assert out["peak_mb"] <= PEAK_MB, out
    assert out["after_a_small_mission_mb"] - out["idle_mb"] <= RETURN_MB, out
