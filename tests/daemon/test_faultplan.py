"""Fault schedules: the flag shorthands, the TOML file, order checks and the mission's schedule."""

from __future__ import annotations

import pytest

from aicbba_cli.swarm_opts import swarm_options
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.faultplan import (
    ClockSkew,
    FaultPlan,
    NetChange,
    Partition,
    ProcessEvent,
    check_order,
    load_fault_plan,
    mission_schedule,
    parse_partition,
    parse_skew,
    partition_at,
    skew_list,
)

TOML = """
[[event]]
at = 1.0
partition = [["a0", "a1"], ["a2", "a3"]]
[[event]]
at = 3.0
heal = true
[[event]]
at = 0.5
hang = "a2"
[[event]]
at = 2.5
resume = "a2"
[[event]]
at = 2.0
drop = 0.3
latency_ms = 20.0
[clock_skew]
a1 = -600000
"""


def test_partition_flag_parses_groups_and_time():
    assert parse_partition("a0,a1|a2,a3@1.5") == ((("a0", "a1"), ("a2", "a3")), 1.5)


@pytest.mark.parametrize("spec", ["a0,a1@1", "a0,a1|a2", "a0|a0@1", "a0||a1@1", "a0|a1@-1", "a0|a1@x"])
def test_bad_partitions_name_the_flag(spec):
    with pytest.raises(ValueError, match="^partition: "):
        parse_partition(spec)


def test_skew_flag():
    assert parse_skew("a1=+600000") == ("a1", 600000.0)
    assert parse_skew("a1=-5") == ("a1", -5.0)
    for bad in ("a1", "=5", "a1=x", "a1=1e12"):
        with pytest.raises(ValueError, match="^clock-skew: "):
            parse_skew(bad)


def test_toml_plan_holds_every_kind(tmp_path):
    f = tmp_path / "faults.toml"
    f.write_text(TOML)
    plan = load_fault_plan(f)
    assert plan.process == (ProcessEvent(0.5, "hang", "a2"), ProcessEvent(2.5, "resume", "a2"))
    assert [e.what for e in plan.process] == ["hang", "resume"] and plan.process[0].agent == "a2"
    assert plan.partitions == (Partition((("a0", "a1"), ("a2", "a3")), 1.0),)
    assert plan.heals == (3.0,)
    assert plan.net == (NetChange(2.0, (("drop", 0.3), ("latency_ms", 20.0))),)
    assert plan.clock_skew == (ClockSkew("a1", -600000.0),)


@pytest.mark.parametrize(
    "text, field",
    [
        ("[[event]]\nkill = 'a1'\n", "faults.event[0].at"),
        ("[[event]]\nat = 1\nkill = 'a1'\nhang = 'a2'\n", "faults.event[0]"),
        ("[[event]]\nat = 1\nbogus = 1\n", "faults.event[0].bogus"),
        ("[[event]]\nat = 1\ndrop = 1.5\n", "faults.event[0].drop"),
        ("[[event]]\nat = 1\nheal = false\n", "faults.event[0].heal"),
        ("[other]\n", "faults.other"),
        ("[clock_skew]\na1 = 'x'\n", "faults.clock_skew.a1"),
        ("not toml [", "faults"),
    ],
)
def test_bad_toml_names_the_field(tmp_path, text, field):
    f = tmp_path / "f.toml"
    f.write_text(text)
    with pytest.raises(ValueError) as exc:
        load_fault_plan(f)
    assert str(exc.value).startswith(field + ":"), str(exc.value)


@pytest.mark.parametrize(
    "process, partitions, heals, message",
    [
        ([(1.0, "restart", "a1")], [], [], "restart: a1@1 has no kill"),
        ([(2.0, "kill", "a1"), (1.0, "restart", "a1")], [], [], "restart: a1@1 has no kill"),
        ([(1.0, "resume", "a1")], [], [], "resume: a1@1 has no hang"),
        ([(1.0, "kill", "a1"), (2.0, "hang", "a1")], [], [], "hang: a1@2 comes after"),
        ([], [], [2.0], "heal: 2 s has no partition"),
        ([], [((("a0",), ("a1",)), 3.0)], [2.0], "heal: 2 s has no partition"),
    ],
)
def test_impossible_schedules_are_refused(process, partitions, heals, message):
    with pytest.raises(ValueError, match=message):
        check_order(process, partitions, heals)


def test_possible_schedule_passes():
    check_order(
        [(0.5, "kill", "a1"), (1.0, "restart", "a1"), (0.2, "hang", "a2"), (0.4, "resume", "a2")],
        [((("a0",), ("a1",)), 1.0)],
        [2.0],
    )


def test_swarm_options_refuse_a_resume_without_hang():
    with pytest.raises(ValueError, match="^resume: "):
        SwarmOptions(faults=FaultPlan(process=(ProcessEvent(1.0, "resume", "a1"),)))


def test_mission_schedule_uses_indices_and_sorts():
    index = {"a0": 0, "a1": 1, "a2": 2, "a3": 3}
    sched = mission_schedule(index, [((("a0", "a1"), ("a2", "a3")), 1.0)], [3.0], [(2.0, (("drop", 0.2),))])
    assert sched == [
        {"at_s": 1.0, "partition": [[0, 1], [2, 3]]},
        {"at_s": 2.0, "drop": 0.2},
        {"at_s": 3.0, "heal": True},
    ]
    assert partition_at(sched, 0.5) is None and partition_at(sched, 1.5) == [[0, 1], [2, 3]]
    assert partition_at(sched, 3.5) is None
    with pytest.raises(ValueError, match="partition: unknown agent 'b9'"):
        mission_schedule(index, [((("a0",), ("b9",)), 1.0)], [], [])


def test_skew_list():
    assert skew_list(("a0", "a1"), ()) is None
    assert skew_list(("a0", "a1"), (("a1", 600000.4),)) == [0, 600000]
    with pytest.raises(ValueError, match="clock-skew: unknown agent"):
        skew_list(("a0",), (("zz", 1.0),))


def test_cli_flags_merge_with_the_file(tmp_path):
    f = tmp_path / "faults.toml"
    f.write_text(TOML)
    none = dict(
        kill=None, restart=None, hang=None, resume=None, partition=None, heal=None, clock_skew=None, linger=None
    )
    opts = swarm_options(
        faults_file=f,
        zenoh={"connect": ()},
        **{**none, "kill": ["a3@4.0"], "heal": [5.0], "partition": ["a0|a1,a2,a3@4.5"]},
    )
    assert ProcessEvent(4.0, "kill", "a3") in opts.schedule and ProcessEvent(0.5, "hang", "a2") in opts.schedule
    assert opts.faults.heals == (5.0, 3.0) and len(opts.faults.partitions) == 2 and opts.zenoh is None
    z = swarm_options(faults_file=None, zenoh={"mode": "client", "connect": ("tcp/127.0.0.1:7447",)}, **none)
    assert z.zenoh is not None and z.zenoh.connect == ("tcp/127.0.0.1:7447",) and z.connect == ()


def test_spawned_agents_never_share_the_orchestrators_identity():
    """``-c FILE`` is the orchestrator's identity (deploy init): refused unless ``--no-spawn``."""
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions

    with pytest.raises(ValueError, match="^config: "):
        SwarmOptions(zenoh=ZenohOptions(config="ids/orchestrator.json5"))
    assert SwarmOptions(zenoh=ZenohOptions(config="ids/orchestrator.json5"), spawn=False).zenoh is not None
    assert SwarmOptions(zenoh=ZenohOptions(mode="client", connect=("tcp/127.0.0.1:1",))).spawn
