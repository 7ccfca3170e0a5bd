"""The robot's plan and the live view on real sessions: hand-started daemons on a loopback router,
a mission from ``swarm run --no-spawn`` that then exits; a :class:`Robot` reads its agent's plan
(a late reader, from the queryable) and ``aicbba swarm status`` derives the agreed allocation from
the agents alone. A killed agent is ``gone`` and the status exits 3."""

from __future__ import annotations

import json
import os
import re
import secrets
import signal
import subprocess
import sys
import time

import pytest
from hand_agents import ROOT, start_agent, stop_agents

from aicbba_daemon.client import Robot
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.orchestrator import run_swarm
from aicbba_daemon.daemon.router import loopback_router

pytestmark = pytest.mark.zenoh


def _status(name: str, endpoint: str, *extra: str) -> tuple[int, dict]:
    cmd = [sys.executable, "-m", "aicbba_cli.main", "swarm", "status", "--swarm", name, "-e", endpoint]
    cmd += ["--no-multicast-scouting", "--json", *extra]
    proc = subprocess.run(
        cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=60
    )
    return proc.returncode, json.loads(proc.stdout) if proc.stdout.strip() else {"stderr": proc.stderr}


def test_robots_read_their_plans_and_the_status_derives_the_agreed_allocation(tmp_path) -> None:
    scn = generate("uniform", 3, 10, seed=6)
    router, endpoint = loopback_router()
    name = f"live-{secrets.token_hex(4)}"
    procs = [start_agent(aid, name, endpoint) for aid in scn.agent_ids]
    try:
        opts = SwarmOptions(swarm=name, connect=(endpoint,), spawn=False, timeout_s=40.0, progress=False)
        result, code = run_swarm(scn, opts)
        assert code == 0
        for aid in scn.agent_ids:
            with Robot(aid, swarm=name, connect=endpoint) as robot:
                plan = robot.plan(timeout=10.0)
                deadline = time.monotonic() + 10
                while not plan.agreed and time.monotonic() < deadline:
                    plan = robot.plan()
                    time.sleep(0.05)
                assert plan.agent == aid and plan.agreed
                assert [t.id for t in plan.tasks] == result["assignment"][aid]
                pos = {t.id: t.position for t in scn.tasks}
                assert all(t.position == tuple(pos[t.id]) for t in plan.tasks)
                assert robot.refused == 0
        example = re.search(r"```python\n(.*?)```", (ROOT / "docs" / "live.md").read_text(), re.S).group(1)
        script = tmp_path / "robot.py"
        script.write_text(example)
        proc = subprocess.run(
            [sys.executable, str(script), "a1", name, endpoint],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 0, proc.stderr
        last = proc.stdout.strip().splitlines()[-1]
        assert last.startswith("a1 revision ") and "(agreed)" in last
        assert re.findall(r"(t\d+) \(", last) == result["assignment"]["a1"] or (
            not result["assignment"]["a1"] and last.endswith("idle")
        )
        code, view = _status(name, endpoint)
        assert code == 0, view
        assert view["agreed"] and not view["conflicts"] and view["swarm"] == name
        assert {a: v["plan"] for a, v in view["agents"].items()} == result["assignment"]
        assert all(v["state"] == "live" for v in view["agents"].values())
        owned = {t for tasks in result["assignment"].values() for t in tasks}
        assert set(view["tasks"]) == set(scn.task_ids)
        for tid, t in view["tasks"].items():
            assert t["state"] == ("planned" if tid in owned else "open")
            assert (t["owner"] is not None) == (tid in owned)
        watch = subprocess.Popen(
            [sys.executable, "-m", "aicbba_cli.main", "swarm", "status", "--swarm", name, "-e", endpoint]
            + ["--no-multicast-scouting", "--watch", "--json", "--wait", "0.5"],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            first = watch.stdout.readline()  # the first view, then one line per change until Ctrl-C
            assert json.loads(first)["agreed"]
            watch.send_signal(signal.SIGINT)
            assert watch.wait(20) == 0  # the last view's code: agreed
        finally:
            if watch.poll() is None:
                watch.kill()
                watch.wait(10)
        procs[2].kill()
        procs[2].wait(10)
        code, view = _status(name, endpoint)
        assert code == 3, view
        assert view["agents"][scn.agent_ids[2]]["state"] == "gone" and not view["agreed"]
    finally:
        stop_agents(procs)
        router.close()


def test_status_of_an_empty_swarm_is_not_agreed_and_bad_flags_are_one_line() -> None:
    router, endpoint = loopback_router()
    try:
        code, view = _status(f"none-{secrets.token_hex(3)}", endpoint, "--wait", "0.3")
        assert code == 1 and view["mission"] is None and view["agents"] == {}
        cmd = [sys.executable, "-m", "aicbba_cli.main", "swarm", "status", "--wait", "0", "-e", endpoint]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=30)
        assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "--wait" in proc.stderr
    finally:
        router.close()


def test_the_watch_wakes_its_waiter_on_a_plan_and_not_otherwise():
    import threading
    import time as _time

    from aicbba_daemon.daemon.live_view import SwarmWatch
    from aicbba_daemon.transport.keys import SwarmKeys
    from aicbba_daemon.transport.plans import Plan, encode_plan

    watch = SwarmWatch(transport=None, keys=SwarmKeys("w"))  # type: ignore[arg-type]
    t0 = _time.monotonic()
    assert not watch.wait(0.05) and _time.monotonic() - t0 >= 0.04
    plan = Plan(agent="a0", mission="m", revision=1, agreed=True, digest="d", tasks=())
    threading.Timer(0.02, lambda: watch._on_plan("", encode_plan(plan))).start()
    t0 = _time.monotonic()
    assert watch.wait(2.0) and _time.monotonic() - t0 < 1.0
    assert watch.plans["a0"].revision == 1
    assert not watch.wait(0.01)  # the news was taken


def test_a_view_that_leaves_feasibility_unjudged_gives_the_same_agreement_and_a_known_mission_is_not_fetched():
    """``announce`` looks at ``view(judge=False)`` after every plan: the same agreement verdict
    as the full view, no feasibility judged; the mission it announces is held as it knows it
    (``knows``: no agent is asked for it; this watch has no transport to ask with)."""
    import time as _time

    from aicbba_daemon.daemon.live_view import SwarmWatch
    from aicbba_daemon.daemon.tasks import took
    from aicbba_daemon.transport.keys import SwarmKeys
    from aicbba_daemon.transport.plans import Plan, PlannedTask
    from aicbba_daemon.transport.wire import Mission

    scn = generate("tight", 2, 8, seed=3)
    mission = Mission(mission_id="m7", scenario=scn.to_json(), algorithm="cbba", heuristic="H1", seed=0, fault={})
    watch = SwarmWatch(transport=None, keys=SwarmKeys("w"))  # type: ignore[arg-type]
    watch.knows(mission)
    every = tuple(PlannedTask(id=t.id, position=tuple(t.position), reward=t.reward) for t in scn.tasks)
    now = _time.monotonic()
    watch.tokens = set(scn.agent_ids)
    watch.beats = dict.fromkeys(scn.agent_ids, now)
    for aid, tasks in zip(scn.agent_ids, (every, ())):  # a0 holds every task: past its budget
        watch.plans[aid] = Plan(agent=aid, mission="m7", revision=1, agreed=True, digest="d", tasks=tasks)
    full, quick = watch.view(), watch.view(judge=False)
    assert full["infeasible"] and "a0" in full["infeasible"] and full["exit_code"] == 1
    assert quick["infeasible"] == {}
    assert took(full, "m7") == took(quick, "m7") is True
    watch.plans["a1"] = Plan(agent="a1", mission="m7", revision=2, agreed=False, digest="e", tasks=())
    assert took(watch.view(), "m7") == took(watch.view(judge=False), "m7") is False
