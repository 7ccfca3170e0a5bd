"""Live runs: ``swarm run --events FILE [--drive SPEED]`` (docs/live.md, "Live runs"). The
schedule's checks, the violations judged from the agents' plans, and one real spawned swarm that
takes task events, a newcomer, a leave and robots that drive their plans to the end."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hand_agents import ROOT

from aicbba_daemon.daemon.live_events import load_events, parse_events
from aicbba_daemon.daemon.live_run import LiveRun

SCHEDULE = """
[[event]]
at_s = 0.2
add = [{ id = "n1", position = [40, 40], reward = 60 }]

[[event]]
at_s = 0.4
cancel = "t3"
replan = "last:1"

[[event]]
at_s = 0.6
report = { agent = "a0", position = [10, 10] }

[[event]]
at_s = 0.8
join = { id = "r9", start = [50, 50], energy = 400 }

[[event]]
at_s = 1.2
leave = "a1"
"""


def test_a_schedule_is_read_in_time_order_and_every_bad_field_is_named(tmp_path):
    path = tmp_path / "ev.toml"
    path.write_text(SCHEDULE)
    events = load_events(path)
    assert [e.kind for e in events] == ["add", "cancel", "report", "join", "leave"]
    assert events[1].args == ["t3"] and events[1].replan == "last:1"
    late_first = parse_events({"event": [{"at_s": 2, "leave": "a1"}, {"at_s": 1, "cancel": ["t1"]}]})
    assert [e.kind for e in late_first] == ["cancel", "leave"]
    bad = {
        "event[0].at_s": {"at_s": -1, "leave": "a1"},
        "event[0]: needs exactly one of": {"at_s": 1, "leave": "a1", "cancel": "t1"},
        "event[0].started.task": {"at_s": 1, "started": {"agent": "a1"}},
        "event[0].report.position": {"at_s": 1, "report": {"agent": "a1", "position": [1, "x"]}},
        "event[0].report.energy": {"at_s": 1, "report": {"agent": "a1", "position": [1, 2], "energy": -1}},
        "event[0].replan": {"at_s": 1, "leave": "a1", "replan": "full"},
        "event[0].join": {"at_s": 1, "join": {"id": "r1"}},
        "event[0].colour": {"at_s": 1, "leave": "a1", "colour": "red"},
        "event[0].add": {"at_s": 1, "add": []},
    }
    for field, ev in bad.items():
        with pytest.raises(ValueError) as exc:
            parse_events({"event": [ev]})
        assert str(exc.value).startswith(field), (field, str(exc.value))
    with pytest.raises(ValueError, match="^event: no"):
        parse_events({})
    (tmp_path / "bad.toml").write_text("[[event]\n")
    with pytest.raises(ValueError, match="^--events: cannot read"):
        load_events(tmp_path / "bad.toml")


def test_bad_schedules_stop_swarm_run_before_anything_starts(tmp_path):
    (tmp_path / "ev.toml").write_text('[[event]]\nat_s = 1\nstarted = { agent = "a0" }\n')
    cmd = [sys.executable, "-m", "aicbba_cli.main", "swarm", "run", "--agents", "2", "--tasks", "3"]
    run = subprocess.run(
        [*cmd, "--events", str(tmp_path / "ev.toml")], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [
        "error: event[0].started.task: missing (a string)"
    ]
    run = subprocess.run([*cmd, "--drive", "0"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert run.returncode == 2 and "drive" in run.stderr and run.stdout == ""


def _view(**agents):
    rows = {
        a: {"state": "live", "plan": p, "agreed": True, "digest": "d", "executing": None, "done": []}
        for a, p in agents.items()
    }
    tasks = {t: {"owner": a} for a, p in agents.items() for t in p}
    return {"mission": "m", "agents": rows, "tasks": tasks, "conflicts": []}


def test_violations_are_judged_from_the_plans():
    run = LiveRun.__new__(LiveRun)
    run.retired, run.executing, run.sides = {"t3"}, {"t5": "a0"}, None
    assert run.judge(_view(a0=["t5"], a1=["t1"])) == []
    assert run.judge(_view(a0=["t5"], a1=["t3"])) == ["retired task t3 back in the plan of a1"]
    assert run.judge(_view(a0=[], a1=["t5"])) == ["executing task t5 of a0 moved to a1"]
    assert run.judge(_view(a0=[], a1=[])) == ["executing task t5 of a0 moved to None"]
    run.retired.add("t5")  # cancelled while its robot drove to it: it leaves every plan, no violation
    assert run.judge(_view(a0=[], a1=[])) == []
    run.retired.discard("t5")
    view = _view(a0=["t5", "t1"], a1=["t1"])
    view["conflicts"] = ["t1"]
    assert run.judge(view) == ["task t1 in two plans"]
    assert not run.agreed(view)


def test_under_a_partition_a_live_run_judges_each_side_on_its_own():
    """Split, a task in a plan on each side (its executing one too) is no violation and each side
    agrees on its own digest; two holders on one side still are."""
    run = LiveRun.__new__(LiveRun)
    run.retired, run.executing, run.sides = set(), {"t5": "a0"}, {"a0": 0, "a1": 1}
    view = _view(a0=["t5", "t1"], a1=["t1", "t5"])
    view["agents"]["a1"]["digest"] = "e"
    view["conflicts"] = ["t1", "t5"]
    view["tasks"] = {t: {"owner": None, "holders": ["a0", "a1"]} for t in ("t1", "t5")}
    assert run.judge(view) == [] and run.agreed(view, "m")
    run.sides = {"a0": 0, "a1": 0}
    assert run.judge(view) == ["task t1 in two plans", "task t5 in two plans"] and not run.agreed(view)


@pytest.mark.zenoh
def test_a_live_run_takes_events_a_newcomer_a_leave_and_drives_every_plan_to_the_end(tmp_path):
    (tmp_path / "ev.toml").write_text(SCHEDULE)
    cmd = [sys.executable, "-m", "aicbba_cli.main", "swarm", "run", "--agents", "4", "--tasks", "12", "--seed", "2"]
    run = subprocess.run(
        [*cmd, "--events", str(tmp_path / "ev.toml"), "--drive", "80", "--json", "--timeout", "30"],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    live = json.loads(run.stdout)["live"]
    assert [e["event"] for e in live["events"]] == ["add", "cancel", "report", "join", "leave"]
    assert all(e["agreed"] and not e["violations"] for e in live["events"]) and not live["violations"]
    assert live["agreed"] and live["exit_code"] == 0
    assert "r9" in live["assignment"] and "a1" not in live["assignment"]  # joined; left
    done = [t for ts in live["done"].values() for t in ts]
    assert len(done) == len(set(done)) and "t3" not in done  # each task done once; the cancelled never
    assert all(not plan for plan in live["assignment"].values())  # the robots drove every plan to the end
    assert live["banked"] > 0 and live["timeline"][-1]["banked"] == pytest.approx(live["banked"])
