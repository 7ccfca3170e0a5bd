"""The mission's fault schedule and clock skews as one agent checks and applies them."""

from __future__ import annotations

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.mission import MissionRun
from aicbba_daemon.daemon.schedule import FaultSchedule, parse_schedule, parse_skews
from aicbba_daemon.transport.wire import Mission

SCHEDULE = [
    {"at_s": 0.5, "partition": [[0, 1], [2]]},
    {"at_s": 1.0, "drop": 0.5, "latency_ms": 20},
    {"at_s": 2.0, "heal": True},
]


def test_schedule_parsed_and_handed_out_in_order():
    """Events come out once each, when their time has come; unlisted agents form one more group."""
    sched = FaultSchedule(parse_schedule(SCHEDULE, 4))
    assert sched.due(0.4) == [] and sched.next_at == 0.5
    (part,) = sched.due(0.6)
    assert part.kind == "partition" and part.groups == (frozenset({0, 1}), frozenset({2}), frozenset({3}))
    assert [e.kind for e in sched.due(5.0)] == ["net", "heal"] and sched.due(9.0) == []
    assert sched.next_at == float("inf")


@pytest.mark.parametrize(
    "spec",
    [
        "x",
        [{"partition": [[0]]}],
        [{"at_s": -1, "heal": True}],
        [{"at_s": 2, "heal": True}, {"at_s": 1, "heal": True}],
        [{"at_s": 1, "heal": False}],
        [{"at_s": 1, "partition": [[0, 1], [1, 2]]}],
        [{"at_s": 1, "partition": [[0, 9]]}],
        [{"at_s": 1, "partition": []}],
        [{"at_s": 1, "drop": 1.0}],
        [{"at_s": 1, "latency_ms": 1e9}],
        [{"at_s": 1, "drop": True}],
        [{"at_s": 1, "heal": True, "drop": 0.1}],
        [{"at_s": 1}],
        [{"at_s": float("nan"), "heal": True}],
        [{"at_s": 1, "partition": [[True]]}],
    ],
)
def test_bad_schedules_refused(spec):
    """Unsorted, out-of-range, overlapping or mixed events refuse the schedule (and so the mission)."""
    with pytest.raises(ValueError, match="fault.schedule"):
        parse_schedule(spec, 3)


def test_skews_checked():
    """One integer per agent within a day; absent means none."""
    assert parse_skews(None, 2) == [0, 0] and parse_skews([600_000, -600_000], 2) == [600_000, -600_000]
    for bad in ([1], [1, 2.5], [True, 0], [0, 86_400_001], "x"):
        with pytest.raises(ValueError, match="clock_skew_ms"):
            parse_skews(bad, 2)


def test_mission_run_applies_partition_net_changes_and_heal():
    """A partition restricts whom the agent hears to its own group; a net event changes the fault
    injector from then on (keeping what it does not name); a heal lifts the partition."""
    scn = generate("uniform", 4, 6, seed=1)
    fault = {"drop": 0.1, "jitter_ms": 3.0, "schedule": SCHEDULE, "clock_skew_ms": [0, 0, -600_000, 0]}
    run = MissionRun(Mission(mission_id="m", scenario=scn.to_json()), scn, 2, "H2", fault, set(), 0.0)
    assert run.skew_s == -600.0 and run.session.hears(0)
    for ev in run.schedule.due(0.5):
        run.apply(ev)
    assert run.session.group == frozenset({2}) and not run.session.hears(0) and run.session.hears(2)
    for ev in run.schedule.due(1.0):
        run.apply(ev)
    c = run.injector.config
    assert (c.drop, c.latency, c.jitter) == (0.5, 20.0, 3.0)
    for ev in run.schedule.due(2.0):
        run.apply(ev)
    assert run.session.group is None and run.session.hears(0)
