"""The fault campaign: its independent checker on hand-made results, its plans, its outputs, its CLI,
and (marked ``zenoh``) a tiny campaign of real swarms end to end."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner

from aicbba_cli.main import app
from aicbba_daemon.core.scoring import make_result
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.experiments.campaign import CLASSES, INSIDER_VARIANTS, ZOMBIE_CLASSES, plan, summarize, write_outputs
from aicbba_daemon.experiments.campaign_check import Expected, check_result, check_verdict, recompute
from aicbba_daemon.experiments.rigs import Rig
from aicbba_daemon.experiments.zombies import LINGER_S

DOC = {
    "version": 1,
    "name": "hand",
    "agents": [
        {"id": "a0", "start": [0, 0], "end": [0, 0], "energy": 100.0, "capacity": 2},
        {"id": "a1", "start": [10, 0], "energy_per_distance": 2.0, "capabilities": ["lift"]},
        {"id": "a2", "start": [0, 10], "capabilities": ["survey"]},
    ],
    "tasks": [
        {"id": "t0", "position": [3, 4], "reward": 50.0},
        {"id": "t1", "position": [10, 5], "reward": 30.0, "requires": "lift"},
        {"id": "t2", "position": [0, 20], "reward": 20.0},
        {"id": "t3", "position": [40, 0], "reward": 90.0},
    ],
}
ALL = Expected(0, live=("a0", "a1", "a2"))


def result_of(assignment: dict[str, list[str]]) -> dict:
    """A result as the project builds it (scored by the project's code), every agent live and agreed."""
    scn = scenario_from_dict(DOC)
    paths = [[scn.task_index[t] for t in assignment.get(a, [])] for a in scn.agent_ids]
    per_agent = {
        a: {"state": "live", "alive": True, "reported": True, "settled": True, "digest": "d1"} for a in scn.agent_ids
    }
    return make_result(
        scn,
        "cbba",
        "H1",
        paths,
        metrics={"per_agent": per_agent},
        extra={"verdict": {"ok": True, "reasons": [], "silent": [], "departed": [], "revision": 0, "exit_code": 0}},
    )


GOOD = {"a0": ["t0"], "a1": ["t1"], "a2": ["t2"]}


def test_checker_recomputes_by_the_contract():
    """Path lengths with and without an end, energy per distance, and the score, by hand."""
    ours = recompute(DOC, GOOD)
    # a0: 0,0 -> 3,4 -> 0,0 = 10; a1: 10,0 -> 10,5 = 5 at 2 per distance; a2: 0,10 -> 0,20 = 10
    assert ours["total_distance"] == pytest.approx(25.0)
    assert ours["score"] == pytest.approx((50 - 10) + (30 - 10) + (20 - 10))
    assert ours["conflicts"] == 0 and ours["problems"] == [] and ours["tasks_assigned"] == 3
    assert check_result(DOC, result_of(GOOD), ALL) == []
    assert check_verdict(result_of(GOOD), 0, ALL) == []


def test_checker_finds_a_conflict():
    problems = check_result(DOC, result_of({"a0": ["t0"], "a2": ["t0", "t2"]}), ALL)
    assert any(p.startswith("conflict: t0 held by a0, a2") for p in problems)
    # a partitioned swarm allocates per component: a task may repeat across components, not within one
    split = Expected(3, live=("a0", "a1", "a2"), components=(("a0",), ("a1", "a2")))
    assert not any("conflict" in p for p in check_result(DOC, result_of({"a0": ["t0"], "a2": ["t0"]}), split))
    assert any(
        p.startswith("conflict: t2 held by a1, a2")
        for p in check_result(DOC, result_of({"a1": ["t2"], "a2": ["t2"]}), split)
    )


@pytest.mark.parametrize(
    "assignment, what",
    [
        ({"a0": ["t2", "t3"]}, "energy"),  # 0,0 -> 0,20 -> 40,0 -> 0,0 = 20 + 44.7 + 40 > 100
        ({"a0": ["t0", "t2", "t3"]}, "capacity"),  # 3 tasks, capacity 2
        ({"a2": ["t1"]}, "lacks 'lift'"),  # a2 can only survey
    ],
)
def test_checker_finds_an_infeasible_path(assignment, what):
    problems = check_result(DOC, result_of(assignment), ALL)
    assert any(p.startswith("infeasible") and what in p for p in problems), problems
    ok_path = recompute(DOC, {"a0": ["t0", "t3"], "a1": [], "a2": []})  # 5 + 37.2 + 40 = 82.2 <= 100
    assert ok_path["problems"] == []


def test_checker_finds_a_wrong_score_and_distance():
    res = result_of(GOOD)
    res["score"] += 0.5
    res["total_distance"] *= 1.01
    res["metrics"].update(time_to_converge_s=2.5, wall_s=2.0)
    problems = check_result(DOC, res, ALL)
    assert any(p.startswith("score:") for p in problems) and any(p.startswith("total_distance:") for p in problems)
    assert "time_to_converge_s 2.5 outside 0..wall_s 2.0" in problems


def test_checker_finds_a_missing_live_agent_and_a_gone_agent_holding_tasks():
    res = result_of(GOOD)
    res["metrics"]["per_agent"]["a1"]["state"] = "silent"
    assert any("not agreed: a1 is silent" in p for p in check_result(DOC, res, ALL))
    res = result_of(GOOD)
    res["metrics"]["per_agent"]["a2"]["digest"] = "other"
    assert any("2 digests" in p for p in check_result(DOC, res, ALL))
    res = result_of(GOOD)
    del res["assignment"]["a2"]
    assert "assignment: agent a2 missing" in check_result(DOC, res, ALL)
    killed = Expected(0, live=("a0", "a1"), gone=("a2",), departed=("a2",))
    assert "gone agent a2 holds 1 tasks" in check_result(DOC, result_of(GOOD), killed)


def test_verdict_check_names_every_difference():
    res = result_of(GOOD)
    problems = check_verdict(res, 0, Expected(3, live=("a0", "a1"), silent=("a2",)))
    assert "exit 0, expected 3" in problems and "silent [], expected ['a2']" in problems
    assert "verdict ok is True" in problems
    split = Expected(3, live=("a0", "a1", "a2"), components=(("a0",), ("a1", "a2")))
    res["components"] = [["a2", "a1"], ["a0"]]
    res["verdict"].update(ok=False, exit_code=3)
    assert check_verdict(res, 3, split) == []
    assert any(p.startswith("components") for p in check_verdict(res, 3, ALL))
    assert any("verdict exit_code 3 but the run exited 0" in p for p in check_verdict(res, 0, split))


def test_the_insider_must_be_named_alone_and_no_honest_bid_refused():
    """The verdict's warnings and the per-sender counts must name the insider, and only it; any
    other suspicious kind (an honest agent's bid refused) fails the check."""
    named = Expected(0, live=("a0", "a1", "a2"), named=("a1",))
    res = result_of(GOOD)
    res["metrics"]["suspicious"] = {"agents_forged_stamp": {"a1": 18, "total": 18}, "stale_mission": {"a0": 2}}
    res["verdict"]["warnings"] = ["suspicious traffic: agents_forged_stamp a1 (18), total (18)"]
    assert check_verdict(res, 0, named) == []
    assert check_verdict(res, 0, Expected(0, live=named.live, named=("a2",))) == [
        "agents_forged_stamp names ['a1'], expected ['a2']",
        "warnings do not name a2: ['suspicious traffic: agents_forged_stamp a1 (18), total (18)']",
    ]
    res["metrics"]["suspicious"]["agents_invalid_bid"] = {"total": 3}  # an honest agent's bid refused
    res["verdict"]["warnings"].append("suspicious traffic: agents_invalid_bid total (3)")
    assert check_verdict(res, 0, named) == [
        "honest traffic refused or suspicious: agents_invalid_bid",
        "warnings other than agents_forged_stamp: ['suspicious traffic: agents_invalid_bid total (3)']",
    ]
    res["metrics"]["suspicious"] = {}
    res["verdict"]["warnings"] = []
    assert check_verdict(res, 0, named) == [
        "agents_forged_stamp names [], expected ['a1']",
        "warnings do not name a1: []",
    ]


@pytest.mark.parametrize("cls", CLASSES)
def test_every_class_plans_valid_swarm_options(cls):
    ids = tuple(f"a{i}" for i in range(10))
    kwargs, expected, rig = plan(cls, ids, 3)
    assert (kwargs, expected, rig) == plan(cls, ids, 3)  # reproducible from the seed
    opts = SwarmOptions(**kwargs)
    assert expected.exit_code == (3 if cls in ("hang", "partition") else 0)
    assert set(expected.live) | set(expected.gone) == set(ids)
    if cls in ("kill", "hang"):
        assert len(expected.gone) == 1 and len(opts.schedule) == 1
    if cls.startswith("partition"):
        ((groups, at),) = opts.faults.partitions
        assert (
            at == 0.5
            and sorted(a for g in groups for a in g) == sorted(ids)
            and opts.faults.heals == ((2.5,) if cls == "partition-heal" else ())
        )
    if cls == "clock-skew":
        assert sorted(s.ms for s in opts.faults.clock_skew) == [-600000.0, 600000.0]
        lagging = next(s.agent for s in opts.faults.clock_skew if s.ms < 0)
        assert [(e.what, e.agent) for e in opts.schedule] == [("kill", lagging), ("restart", lagging)]
    if cls == "insider":  # a live insider forging the others' stamps, named alone
        variant, count, victims = rig.forgery
        assert expected.named == (rig.insider,) and expected.live == ids and not expected.gone
        assert variant in INSIDER_VARIANTS and count == "5"
        assert sorted(ids[int(v)] for v in victims.split(",")) == sorted(set(ids) - {rig.insider})
    elif cls == "relay-router":  # a third of the agents behind the relay, departed when it dies
        assert len(rig.relay) == 3 and expected.gone == expected.departed == rig.relay
        assert rig.relay_kill_at is not None and 0.1 <= rig.relay_kill_at <= 0.5
    elif cls in ZOMBIE_CLASSES:  # they come back: every agent live at the end, after a linger
        assert rig.zombie == cls and expected.live == ids and not expected.gone
        assert opts.linger_s == LINGER_S[cls] and rig.relay_kill_at is None
        assert len(rig.relay) == 3 if cls == "relay-return" else rig.hung in ids
    else:
        assert rig == Rig()
    with pytest.raises(ValueError, match="classes: unknown"):
        plan("meteor", ids, 0)


def _row(cls, seed, right, ttc):
    return {
        "class": cls,
        "seed": seed,
        "exit_code": 0 if right else 1,
        "expected": 0,
        "verdict_ok": right,
        "verdict_right": right,
        "reasons": "",
        "warnings": "",
        "check_passed": True,
        "problems": "" if right else "exit 1",
        "time_to_converge_s": ttc,
        "wall_s": 1.0,
        "revisions": "0",
        "swarm": "s",
        "events": [],
        "result": {"verdict": {}},
    }


def test_summary_and_outputs(tmp_path):
    rows = [_row("drop", s, True, t) for s, t in enumerate((0.1, 0.2, 0.3, 0.4, 1.0))] + [_row("kill", 0, False, None)]
    summary = summarize(rows)
    assert summary["drop"]["ttc_median_s"] == pytest.approx(0.3) and summary["drop"]["ttc_p90_s"] == pytest.approx(0.76)
    assert summary["kill"] == {**summary["kill"], "runs": 1, "verdict_right": 0, "ttc_median_s": None}
    write_outputs(rows, tmp_path, {"runs": 5})
    table = list(csv.DictReader((tmp_path / "faults.csv").open()))
    assert len(table) == 6 and table[-1]["class"] == "kill" and table[-1]["verdict_right"] == "False"
    doc = json.loads((tmp_path / "faults.json").read_text())
    assert doc["all_right"] is False and doc["summary"]["drop"]["runs"] == 5 and "result" not in doc["rows"][0]
    assert (tmp_path / "runs" / "kill-s0.json").is_file() and not (tmp_path / "runs" / "drop-s0.json").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--classes", "drop,meteor"], "--classes: unknown class 'meteor'"),
        (["--runs", "0"], "--runs/--tasks"),
        (["--agents", "1"], "--agents"),
        (["--timeout", "0"], "--timeout"),
        (["--out", "FILE"], "is a file"),
    ],
)
def test_bad_flags_are_one_line_errors(tmp_path, args, message):
    (tmp_path / "FILE").write_text("x")
    args = [str(tmp_path / a) if a == "FILE" else a for a in args]
    res = CliRunner().invoke(app, ["experiment", "faults", "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert not (tmp_path / "o" / "faults.csv").exists()


@pytest.mark.zenoh
def test_tiny_campaign_end_to_end(tmp_path):
    """Two classes, one seed, 4 agents x 12 tasks: real swarms, all three files, the summary as JSON."""
    res = CliRunner().invoke(
        app,
        [
            "experiment",
            "faults",
            "--out",
            str(tmp_path),
            "--runs",
            "1",
            "--agents",
            "4",
            "--tasks",
            "12",
            "--classes",
            "drop,kill",
            "--json",
        ],
    )
    summary = json.loads(res.stdout)
    rows = list(csv.DictReader((tmp_path / "faults.csv").open()))
    assert [r["class"] for r in rows] == ["drop", "kill"]
    doc = json.loads((tmp_path / "faults.json").read_text())
    assert doc["summary"] == summary["summary"] and doc["all_right"] == summary["all_right"]
    assert res.exit_code == (0 if summary["all_right"] else 1), res.stderr
    assert (tmp_path / "faults.png").stat().st_size > 0
    assert res.stderr.count("faults ") >= 2  # one progress line per run
    for r in rows:  # the two classes every swarm must get right
        assert r["verdict_right"] == "True" and r["check_passed"] == "True", r["problems"]
    assert rows[1]["exit_code"] == "0" and doc["rows"][1]["events"][0]["what"] == "kill"


@pytest.mark.zenoh
def test_the_insider_and_relay_router_classes_on_real_swarms(tmp_path):
    """4 agents x 12 tasks, one seed each: the insider's forged stamps are refused and it alone is
    named; the agent behind the killed relay router departs and holds nothing, still running."""
    res = CliRunner().invoke(
        app,
        ["experiment", "faults", "--out", str(tmp_path), "--runs", "1", "--agents", "4", "--tasks", "12"]
        + ["--classes", "insider,relay-router", "--seed", "5", "--json"],
    )
    doc = json.loads((tmp_path / "faults.json").read_text())
    assert res.exit_code == 0 and doc["all_right"], doc["rows"]
    insider, relay = doc["rows"]
    assert insider["warnings"].startswith("suspicious traffic: agents_forged_stamp ")
    assert [e["agent"] for e in relay["events"]] == ["relay-router"]


@pytest.mark.zenoh
def test_zombies_come_back_as_new_incarnations_and_the_last_revision_is_the_live_state(tmp_path):
    """4 agents x 12 tasks, one seed each: after two robots started a task, the relay router is
    killed (and started again 3 s later), or an agent hangs past zenoh's lease (12 s); the
    result without them is published, they come back, the orchestrator lingers and publishes
    the next revision, and the live state read 2 s after the run equals it (``check_after``:
    every agent live on one digest, holding what the revision says, the robot that stayed live
    still on its task)."""
    res = CliRunner().invoke(
        app,
        ["experiment", "faults", "--out", str(tmp_path), "--runs", "1", "--agents", "4", "--tasks", "12"]
        + ["--classes", "relay-return,hang-lease", "--seed", "2", "--json"],
    )
    doc = json.loads((tmp_path / "faults.json").read_text())
    assert res.exit_code == 0 and doc["all_right"], doc["rows"]
    relay, hang = doc["rows"]
    assert [e["what"] for e in relay["events"]] == ["kill"] and [e["what"] for e in hang["events"]] == ["hang"]
    assert len(relay["revisions"].split()) >= 2 and hang["revisions"].split()[-1] == "0"
