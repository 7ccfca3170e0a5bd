"""Task events on persistent daemons (docs/live.md): ``aicbba task add`` auctions a new task
without a restart, ``task cancel`` retires tasks for the mission's life, and bad input (a
duplicate, retired or unknown id, a malformed file) is one line, exit 2, and changes nothing.
Hand-started daemons on a loopback router; the mission from ``swarm run --no-spawn``, which exits."""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import time

import pytest
from hand_agents import ROOT, processes_of, start_agent, stop_agents

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.orchestrator import run_swarm
from aicbba_daemon.daemon.router import loopback_router

pytestmark = pytest.mark.zenoh
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def swarm():
    scn = generate("uniform", 4, 12, seed=8)
    router, endpoint = loopback_router()
    name = f"tasks-{secrets.token_hex(4)}"
    procs = [start_agent(aid, name, endpoint) for aid in scn.agent_ids]
    try:
        opts = SwarmOptions(swarm=name, connect=(endpoint,), spawn=False, timeout_s=40.0, progress=False)
        result, code = run_swarm(scn, opts)
        assert code == 0
        yield scn, name, endpoint, result
    finally:
        stop_agents(procs)
        router.close()


def aicbba(swarm, *args: str, stdin: str | None = None) -> tuple[int, dict | str]:
    _, name, endpoint, _ = swarm
    cmd = [sys.executable, "-m", "aicbba_cli.main", *args, "--swarm", name, "-e", endpoint, "--no-multicast-scouting"]
    proc = subprocess.run(cmd, cwd=ROOT, env=ENV, input=stdin, capture_output=True, text=True, timeout=90)
    if proc.stdout.strip().startswith("{"):
        return proc.returncode, json.loads(proc.stdout)
    return proc.returncode, proc.stderr


def view(swarm) -> dict:
    code, v = aicbba(swarm, "swarm", "status", "--json")
    assert isinstance(v, dict), v
    return v


def test_added_tasks_are_auctioned_and_cancelled_ones_never_come_back(swarm):
    scn = swarm[0]
    before = view(swarm)
    new = [
        {"id": "n1", "position": [50.0, 50.0], "reward": 80.0},
        {"id": "n2", "position": [20.0, 80.0], "reward": 60.0},
    ]
    code, out = aicbba(swarm, "task", "add", "-", "--json", stdin=json.dumps(new))
    assert code == 0, out
    assert out["parent"] == before["mission"] and out["revision"] == 1 and out["agreed"]
    after = view(swarm)
    assert after["mission"] == out["mission"] and after["agreed"] and not after["conflicts"]
    plans = {a: v["plan"] for a, v in after["agents"].items()}
    for tid in ("n1", "n2"):  # each new task in at most one plan, and its owner reported as such
        holders = [a for a, p in plans.items() if tid in p]
        assert len(holders) <= 1 and out["owners"][tid] == (holders[0] if holders else None)
    assert set(after["tasks"]) == set(scn.task_ids) | {"n1", "n2"}
    gone = [scn.task_ids[0], "n1"]
    code, out2 = aicbba(swarm, "task", "cancel", *gone, "--json")
    assert code == 0, out2
    assert out2["parent"] == out["mission"] and out2["revision"] == 2 and out2["cancelled"] == gone
    final = view(swarm)
    assert final["agreed"] and not set(gone) & set(final["tasks"])
    assert not any(set(gone) & set(v["plan"]) for v in final["agents"].values())
    # a retired id is refused for the mission's life, and the refusal changes nothing
    code, err = aicbba(swarm, "task", "add", "-", stdin=json.dumps({"id": "n1", "position": [1, 1], "reward": 5}))
    assert code == 2 and isinstance(err, str) and err.strip().count("\n") == 0 and "retired" in err
    code, err = aicbba(swarm, "task", "cancel", "n1")
    assert code == 2 and "already retired" in err
    assert view(swarm)["mission"] == final["mission"]


BAD = [
    (("task", "add", "-"), '{"id": "t1", "position": [1, 1], "reward": 1}', "is already a task"),
    (("task", "add", "-"), '{"id": "z", "position": [1, 1]}', "tasks[0].reward"),
    (("task", "add", "-"), "{not json", "FILE: not JSON"),
    (("task", "add", "-"), "[]", "FILE: must hold"),
    (("task", "cancel", "nope"), None, "unknown task 'nope'"),
    (("task", "cancel", "t2", "t2"), None, "given twice"),
    (("task", "add", "-", "--replan", "some"), '{"id": "q", "position": [1, 1], "reward": 1}', "--replan"),
    (("task", "add", "/nonexistent/tasks.json"), None, "cannot read"),
]


def test_bad_events_are_one_line_exit_2_and_change_nothing(swarm):
    mission = view(swarm)["mission"]
    for args, stdin, message in BAD:
        code, err = aicbba(swarm, *args, stdin=stdin)
        assert code == 2 and isinstance(err, str), (args, err)
        assert err.strip().count("\n") == 0 and message in err, (args, err)
    assert view(swarm)["mission"] == mission


def test_a_robot_locks_its_task_through_a_full_replan_and_a_failed_task_goes_elsewhere(swarm):
    """``Robot.started`` (real sessions): the plan shows the task executing, every agent's view
    gives it to that agent, and a task event with ``--replan full`` leaves it there; ``failed``
    takes it out of the plan for good; starting a task not in the plan is refused; ``done`` banks
    a task and the status shows it done."""
    from aicbba_daemon.client import Robot

    scn, name, endpoint, _ = swarm
    before = view(swarm)
    aid = next(a for a, v in before["agents"].items() if len(v["plan"]) >= 2)
    with Robot(aid, swarm=name, connect=endpoint) as robot:
        plan = robot.plan(timeout=10)
        task = plan.tasks[-1].id
        locked = robot.started(task, timeout=10)
        assert locked.tasks[0].id == task and locked.tasks[0].state == "executing"
        code, out = aicbba(
            swarm,
            "task",
            "add",
            "-",
            "--replan",
            "full",
            "--json",
            stdin='{"id": "r1", "position": [5, 5], "reward": 90}',
        )
        assert code == 0, out
        after = view(swarm)
        assert after["agents"][aid]["executing"] == task and after["tasks"][task]["owner"] == aid
        assert after["tasks"][task]["state"] == "executing"
        freed = robot.failed(task, reason="blocked", timeout=10)
        assert task not in [t.id for t in freed.tasks]
        with pytest.raises(ValueError, match="not in the plan"):
            robot.started(task, timeout=2)
    now = view(swarm)
    bid = next(a for a, v in now["agents"].items() if v["plan"])
    with Robot(bid, swarm=name, connect=endpoint) as robot:
        first = robot.plan(timeout=10).tasks[0]
        nxt, where = first.id, first.position
        robot.started(nxt, timeout=10)
        finished = robot.done(nxt, timeout=10)
        assert nxt in finished.done and nxt not in [t.id for t in finished.tasks] and finished.banked > 0
        moved = robot.report(position=where, energy=5000.0, timeout=10)  # at its done task, plenty left
        assert moved.at == tuple(where) and moved.energy == 5000.0 and nxt in moved.done
        with pytest.raises(ValueError, match="position"):
            robot.report(position=(1.0, float("nan")))
    final = view(swarm)
    assert final["agents"][bid]["at"] == list(where) and final["agents"][bid]["energy"] == 5000.0
    assert final["tasks"][task]["owner"] != aid and final["agreed"]
    assert final["tasks"][nxt] == {"owner": bid, "state": "done", "holders": [bid]}
    assert final["agents"][bid]["done"] == [nxt] and final["agents"][bid]["banked"] == finished.banked


def logged_agent(tmp_path, aid: str, swarm, *extra: str) -> tuple[subprocess.Popen, object]:
    """``start_agent`` with ``--verbose``, its log in a file: a failure message can quote it."""
    _, name, endpoint, _ = swarm
    path = tmp_path / f"{aid}.log"
    with path.open("w") as f:
        proc = start_agent(aid, name, endpoint, *extra, "--verbose", stderr=f)
    return proc, lambda: f"exit {proc.poll()}; log: " + " | ".join(path.read_text().splitlines()[-12:])


def test_a_daemon_restarted_after_the_orchestrator_exited_takes_the_live_mission_from_the_swarm(swarm, tmp_path):
    """The mission lives in the agents: an agent killed and started again, long after ``swarm
    run --no-spawn`` exited and after task events, fetches the current (child) mission from a
    live agent's ``held/<id>`` and the swarm agrees with it on that mission again."""
    scn, name, endpoint, _ = swarm
    current = view(swarm)["mission"]
    victim = scn.agent_ids[-1]
    pids = [p for p in processes_of(name) if f"--id {victim} " in open(f"/proc/{p}/cmdline").read().replace("\0", " ")]
    assert len(pids) == 1
    os.kill(pids[0], signal.SIGKILL)
    deadline = time.monotonic() + 20
    while view(swarm)["agents"][victim]["state"] != "gone":
        assert time.monotonic() < deadline
    again, told = logged_agent(tmp_path, victim, swarm)
    try:
        deadline = time.monotonic() + 30
        while True:
            v = view(swarm)
            if v["agreed"] and v["agents"][victim]["state"] == "live":
                break
            assert time.monotonic() < deadline, (v["agents"], told())
        assert v["mission"] == current and v["agents"][victim]["revision"] is not None
    finally:
        stop_agents([again])


def test_a_newcomer_with_its_robots_description_joins_the_live_mission(swarm, tmp_path):
    """A daemon whose id is not in the mission, started with its robot's flags, joins: every agent
    derives the same mission with it (one mission in every plan, agreed, no task in two plans), and
    the live view lists it live; stopped, it is gone and the others go on agreed."""
    scn, name, endpoint, _ = swarm
    before = view(swarm)
    was_live = {a for a, s in before["agents"].items() if s["state"] == "live"}  # an earlier test stopped one

    def live_agreed(v: dict) -> bool:
        live = [s for s in v["agents"].values() if s["state"] == "live"]
        return not v["conflicts"] and all(s["agreed"] for s in live) and len({s["digest"] for s in live}) == 1

    newcomer, told = logged_agent(tmp_path, "r0", swarm, "--start", "50,50", "--energy", "400")
    try:
        deadline = time.monotonic() + 60
        while True:
            v = view(swarm)
            if (
                v["mission"] != before["mission"]
                and live_agreed(v)
                and v["agents"].get("r0", {}).get("state") == "live"
            ):
                break
            assert time.monotonic() < deadline, (v["mission"], before["mission"], v["agents"], told())
        assert v["mission"].startswith(before["mission"][:40] + "+")
        assert set(v["agents"]) == {*before["agents"], "r0"}
        assert {a for a, s in v["agents"].items() if s["state"] == "live"} == was_live | {"r0"}
    finally:
        stop_agents([newcomer])
    deadline = time.monotonic() + 60
    while True:
        v = view(swarm)
        if v["agents"]["r0"]["state"] == "gone" and live_agreed(v):
            break
        assert time.monotonic() < deadline, v
