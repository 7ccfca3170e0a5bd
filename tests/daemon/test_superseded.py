"""Issue 17, item 6: two orchestrators start missions on one swarm at about the same time. The
agents take the newest; the orchestrator whose mission was superseded used to report every
agent "silent" (exit 3) while they were busy with the other. Now it says so: exit 1, reason
``superseded by mission X`` (X the winner's mission), nobody silent, and neither run warns."""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
import time

import pytest
from hand_agents import ROOT, start_agent, stop_agents  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import loopback_router

pytestmark = pytest.mark.zenoh


def test_the_orchestrator_of_a_superseded_mission_says_so(tmp_path):
    router, ep = loopback_router()
    name = f"sup-{secrets.token_hex(3)}"
    agents = [start_agent(f"a{i}", name, ep) for i in range(3)]
    runs: list[subprocess.Popen] = []
    try:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        for seed in (1, 2):
            f = tmp_path / f"s{seed}.json"
            f.write_text(generate("uniform", 3, 9, seed=seed).dumps())
            cmd = [sys.executable, "-m", "cli.main", "swarm", "run", str(f), "--no-spawn", "-e", ep]
            cmd += [
                "--no-multicast-scouting",
                "--swarm",
                name,
                "--json",
                "--timeout",
                "40",
                "--startup-timeout",
                "60",
                "--latency-ms",
                "400",
            ]
            runs.append(
                subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            )
            time.sleep(0.5)  # the second one publishes while the first mission is still being agreed (400 ms hops)
        outs = [p.communicate(timeout=120) for p in runs]
    finally:
        for p in runs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
        stop_agents(agents)
        router.close()
    docs = [json.loads(out) for out, _ in outs]
    codes = sorted(p.returncode for p in runs)
    assert codes == [0, 1], [err[-500:] for _, err in outs]
    loser = docs[[p.returncode for p in runs].index(1)]
    winner = docs[[p.returncode for p in runs].index(0)]
    reasons = loser["verdict"]["reasons"]
    assert any(r.startswith("superseded by mission ") for r in reasons), reasons
    assert loser["superseded_by"] in reasons[-1]
    assert loser["verdict"]["silent"] == [] and not any(r.startswith("silent") for r in reasons)
    for doc, (_, err) in zip(docs, outs):
        assert doc["verdict"]["warnings"] == [] and "warning:" not in err, (doc["verdict"], err[-500:])
    assert winner["verdict"]["ok"]
