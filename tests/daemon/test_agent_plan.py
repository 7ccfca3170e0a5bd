"""Issue 22.1: the robot's software can read its own tasks. Each agent daemon prints its own path
(tasks in order, with positions and rewards) when a final assignment arrives: a text line, or a
JSON line with ``--json``, on stdout (docs/daemon.md)."""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys

import pytest
from hand_agents import ROOT, stop_agents

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.entry import own_plan
from aicbba_daemon.daemon.orchestrator import run_swarm
from aicbba_daemon.daemon.router import loopback_router


def test_own_plan_lists_the_agents_tasks_in_order_with_positions() -> None:
    scn = generate("uniform", 2, 4, seed=1)
    result = {"assignment": {"a0": ["t2", "t0"], "a1": []}, "verdict": {"ok": True, "revision": 2, "exit_code": 0}}
    plan = own_plan("a0", scn, "m1", result)
    assert plan["mission"] == "m1" and plan["revision"] == 2 and plan["ok"]
    assert [t["id"] for t in plan["tasks"]] == ["t2", "t0"]
    assert plan["tasks"][0]["position"] == list(scn.tasks[2].position)
    assert plan["tasks"][1]["reward"] == scn.tasks[0].reward
    assert own_plan("a1", scn, "m1", result)["tasks"] == []


@pytest.mark.zenoh
def test_hand_started_agents_print_their_own_path_when_the_mission_settles() -> None:
    scn = generate("uniform", 3, 8, seed=4)
    transport, endpoint = loopback_router()
    name = f"plan-{secrets.token_hex(4)}"
    procs = []
    try:
        for i, aid in enumerate(scn.agent_ids):
            cmd = [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", aid, "--swarm", name]
            cmd += ["-e", endpoint, "--no-multicast-scouting", "--once", *(["--json"] if i else [])]
            env = {**os.environ, "PYTHONPATH": str(ROOT)}
            procs.append(subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True))
        opts = SwarmOptions(swarm=name, connect=(endpoint,), spawn=False, timeout_s=40.0, progress=False)
        result, code = run_swarm(scn, opts)
        assert code == 0
        outs = [p.communicate(timeout=30)[0] for p in procs]
        assert [p.returncode for p in procs] == [0, 0, 0]
    finally:
        stop_agents(procs)
        transport.close()
    mission_line = outs[0].strip()  # a0 printed text
    path = result["assignment"]["a0"]
    assert mission_line.startswith("a0: mission ") and "(ok)" in mission_line
    assert all(t in mission_line for t in path) or (not path and mission_line.endswith("no tasks"))
    for aid, text in zip(scn.agent_ids[1:], outs[1:]):
        (line,) = text.strip().splitlines()
        plan = json.loads(line)
        assert plan["agent"] == aid and plan["ok"] and plan["exit_code"] == 0
        assert [t["id"] for t in plan["tasks"]] == result["assignment"][aid]
        for t in plan["tasks"]:
            assert t["position"] == list(scn.tasks[scn.task_index[t["id"]]].position)
