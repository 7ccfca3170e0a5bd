"""The live campaign's independent checker on hand-made traces, and one small campaign on real swarms."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from aicbba_cli.main import app
from aicbba_daemon.experiments.live_campaign import CLASSES, schedule
from aicbba_daemon.experiments.live_check import check_live

SCN = {
    "agents": [
        {"id": "a0", "start": [0, 0], "energy": 100.0, "capacity": 3},
        {"id": "a1", "start": [10, 0], "energy": 100.0},
    ],
    "tasks": [{"id": f"t{k}", "position": [k, 0], "reward": 10.0} for k in range(5)],
}


def row(plan=(), state="live", agreed=True, digest="d", executing=None, done=(), at=None, energy=None) -> dict:
    return {
        "state": state,
        "plan": list(plan),
        "executing": executing,
        "done": list(done),
        "agreed": agreed,
        "digest": digest,
        "at": at,
        "energy": energy,
    }


def view(t: float, **agents: dict) -> dict:
    return {"t_s": t, "mission": "m", "agents": agents}


GOOD = [
    view(0.0, a0=row(["t0", "t1"]), a1=row(["t2"])),
    view(0.5, a0=row(["t0", "t1"], executing="t0"), a1=row(["t2", "t3"])),
    view(1.0, a0=row(["t1"], done=["t0"], at=[0, 0], energy=99.0), a1=row(["t2", "t3"])),
]
CANCEL = [{"event": "cancel", "what": ["t4"], "t_s": 0.1, "elapsed_s": 0.1, "agreed": True}]


def test_a_run_that_keeps_the_rules_passes():
    assert check_live(SCN, GOOD, CANCEL) == []


@pytest.mark.parametrize(
    ("trace", "rows", "found"),
    [
        ([view(0.0, a0=row(["t0"]), a1=row(["t0"]))], [], "task t0 in the plans of a0, a1"),
        ([*GOOD, view(1.5, a0=row(["t1", "t4"]), a1=row(["t2"]))], CANCEL, "retired task t4 in a plan"),
        ([*GOOD, view(1.5, a0=row(["t1"]), a1=row(["t2", "t0"]))], [], "done task t0 back in an agreed plan"),
        ([*GOOD, view(1.5, a0=row(["t1"]), a1=row(["t2"], done=["t0"]))], [], "task t0 done by a1 and by a0"),
        ([GOOD[1], view(0.6, a0=row(["t1"]), a1=row(["t2", "t3", "t0"]))], [], "executing task t0 of a0 (live) moved"),
        ([view(0.0, a0=row(["t0", "t1", "t2", "t3"]), a1=row([]))], [], "capacity 3"),
        ([view(0.0, a0=row(["t4"], at=[-200, 0], energy=5.0), a1=row([]))], [], "needs 204.000 energy, it has 5.000"),
        ([view(0.0, a0=row(["t0"], agreed=False), a1=row([]))], [], "the last view is not agreed"),
        (GOOD, [{"event": "add", "what": ["n1"], "agreed": False, "at_s": 0.3, "why": "timeout"}], "not agreed"),
    ],
)
def test_each_live_rule_is_checked(trace, rows, found):
    problems = check_live(SCN, trace, rows)
    assert any(found in p for p in problems), problems


def test_a_gone_agents_last_plan_and_a_live_agents_given_up_task_are_no_violation():
    """A killed agent's stale plan holds nothing any more; a task its agent gave up (it left the
    plan undone) may go to another; an unagreed view may hold a task twice while it converges."""
    trace = [
        view(0.0, a0=row(["t0"], executing="t0"), a1=row(["t1"])),
        view(0.2, a0=row([]), a1=row(["t1"])),
        view(0.4, a0=row([], state="gone"), a1=row(["t1", "t0"], agreed=False, digest="e")),
        view(0.6, a0=row(["t1"], state="gone"), a1=row(["t1", "t0"])),
    ]
    assert check_live(SCN, trace, []) == []
    late = [*GOOD, view(1.2, a0=row(["t1"], done=["t0"]), a1=row(["t2", "t0"], agreed=False, digest="e")), GOOD[-1]]
    assert check_live(SCN, late, []) == [], "an agent that has not heard of a finish yet, in an unagreed plan"


def test_every_class_schedules_the_same_events_for_a_seed():
    for cls in CLASSES:
        opts, events = schedule(cls, SCN, 3)
        assert (opts, events) == schedule(cls, SCN, 3)
        kinds = [e.kind for e in events if e.kind not in ("partition", "heal")]
        assert kinds[:2] == ["add", "cancel"] and kinds.count("add") == 2
    kinds = [(e.kind, e.at_s) for e in schedule("partition", SCN, 3)[1]]
    assert kinds == [("add", 0.3), ("partition", 0.6), ("cancel", 0.8), ("add", 2.0), ("heal", 2.6)]
    with pytest.raises(ValueError, match="classes: unknown"):
        schedule("meteor", SCN, 0)


@pytest.mark.zenoh
def test_a_small_live_campaign_keeps_every_rule(tmp_path):
    """4 agents x 12 tasks, one seed, a kill and a join while robots drive: every event agreed and
    the independent checker finds no violation in either trace."""
    res = CliRunner().invoke(
        app, ["experiment", "live-faults", "--out", str(tmp_path), "--runs", "1", "--classes", "kill,join", "--json"]
    )
    doc = json.loads((tmp_path / "live_faults.json").read_text())
    assert res.exit_code == 0 and doc["all_ok"], doc["rows"]
    assert [r["class"] for r in doc["rows"]] == ["kill", "join"] and all(r["done"] > 0 for r in doc["rows"])


@pytest.mark.zenoh
@pytest.mark.timeout(120)
def test_a_partition_while_robots_drive_keeps_every_rule_per_side(tmp_path):
    """4 agents x 12 tasks, one seed: split into halves while a task is cancelled and one added,
    then healed; the sides agreed apart (two agreed digests seen in the trace), every event
    agreed, and the independent checker finds no violation."""
    res = CliRunner().invoke(
        app, ["experiment", "live-faults", "--out", str(tmp_path), "--runs", "1", "--classes", "partition", "--json"]
    )
    doc = json.loads((tmp_path / "live_faults.json").read_text())
    (run,) = doc["rows"]
    assert res.exit_code == 0 and doc["all_ok"], run
    assert run["split_views"] > 0 and run["done"] > 0 and run["events"] == 5, run


def test_a_cancel_refused_because_its_task_was_done_is_right_only_if_it_was():
    why = "id: task 't0' is done (its reward is banked): it cannot be cancelled"
    refused = [{"event": "cancel", "what": ["t0"], "t_s": 1.2, "at_s": 0.8, "agreed": False, "why": why}]
    assert check_live(SCN, GOOD, refused) == [], "the trace saw t0 done at 1.0 s"
    early = [{**refused[0], "t_s": 0.2}]
    assert any("was not done then" in p for p in check_live(SCN, GOOD, early))


SCN3 = {**SCN, "agents": [*SCN["agents"], {"id": "a2", "start": [5, 0], "energy": 100.0}]}
SPLIT = [
    {
        "event": "partition",
        "what": [["a0", "a2"], ["a1"]],
        "t_s": 1.0,
        "elapsed_s": 0.1,
        "agreed": True,
        "takeover_s": 3.0,
    },
    {"event": "heal", "what": "all", "t_s": 6.0, "elapsed_s": 0.2, "agreed": True},
]


def test_under_a_partition_each_side_keeps_the_rules_on_its_own():
    """While split (from the partition's put until its heal agreed), each side agrees on its own:
    a task on both sides, done on both, or held on the other side while its agent executes it
    (started during the partition) is no violation; after the heal the swarm's rules hold."""
    trace = [
        view(0.0, a0=row(["t0"]), a1=row(["t1"]), a2=row(["t2"])),
        view(1.5, a0=row(["t0", "t3"]), a1=row(["t1", "t3"], digest="e"), a2=row(["t2"])),
        view(2.0, a0=row(["t3"], executing="t3"), a1=row(["t1", "t3"], digest="e", executing="t3"), a2=row(["t2"])),
        view(3.0, a0=row([], done=["t3"]), a1=row(["t1"], digest="e", done=["t3"]), a2=row(["t2"])),
        view(4.0, a0=row(["t0"]), a1=row(["t1", "t0"], digest="e"), a2=row(["t2"])),
        view(6.5, a0=row(["t0"], done=["t3"]), a1=row(["t1"], done=["t3"]), a2=row(["t2"])),
    ]
    assert check_live(SCN3, trace, SPLIT) == []
    healed = [*trace, view(7.0, a0=row(["t0", "t1"]), a1=row(["t1"]), a2=row(["t2"]))]
    assert any("task t1 in the plans of a0, a1" in p for p in check_live(SCN3, healed, SPLIT))
    same_side = [*trace[:1], view(1.5, a0=row(["t0", "t2"]), a1=row(["t1"], digest="e"), a2=row(["t2"]))]
    assert any("task t2 in the plans of a0, a2" in p for p in check_live(SCN3, same_side, SPLIT))
    apart = [*trace, view(7.0, a0=row(["t0", "t1"]), a1=row(["t1"], digest="e"), a2=row(["t2"]))]
    assert not any("in the plans" in p for p in check_live(SCN3, apart, SPLIT)), "healed, converging: no agreement"
    unhealed = check_live(SCN3, apart, [*SPLIT[:1], {**SPLIT[1], "at_s": 6.0, "agreed": False}])
    assert unhealed == ["event heal all at 6.0 s: not agreed ()"], "still split: only the heal failed"


@pytest.mark.parametrize(
    ("at", "bad"),
    [(2.0, True), (4.5, False)],
)
def test_a_lock_from_before_the_partition_holds_across_it_for_the_takeover_delay(at, bad):
    """a0 executes t0 from before the split: a1 (the other side) may take it only once the
    partition lasted its takeover_s (silence timeout + takeover delay), as if a0 were gone."""
    trace = [
        view(0.5, a0=row(["t0"], executing="t0"), a1=row(["t1"]), a2=row(["t2"])),
        view(at, a0=row(["t0"], executing="t0"), a1=row(["t1", "t0"], digest="e"), a2=row(["t2"])),
    ]
    problems = check_live(SCN3, trace, SPLIT)
    assert any("executing task t0 of a0 (live) moved to a1" in p for p in problems) == bad, problems


def test_a_finish_done_twice_on_one_side_or_known_on_the_finishers_side_is_still_a_violation():
    trace = [
        view(1.5, a0=row([], done=["t0"]), a1=row(["t1"], digest="e"), a2=row(["t2"], done=["t0"])),
        view(2.0, a0=row([]), a1=row(["t1", "t0"], digest="e"), a2=row(["t2", "t0"])),
    ]
    problems = check_live(SCN3, trace, SPLIT)
    assert any("task t0 done by a2 and by a0" in p for p in problems), problems
    assert any("done task t0 back" in p for p in problems) and len([p for p in problems if "back" in p]) == 1
