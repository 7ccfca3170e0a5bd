"""A live run's partitions: the schedule a child mission carries, the partition in force from
receipt, each side's agreement (docs/live.md, "Live runs")."""

from __future__ import annotations

from collections import Counter

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.daemon.faultplan import rebase_schedule
from aicbba_daemon.daemon.live_events import parse_events
from aicbba_daemon.daemon.live_sides import side_conflicts, sides_of, sides_took, split_schedule
from aicbba_daemon.daemon.mission import MissionRun
from aicbba_daemon.daemon.tasks import child_mission
from aicbba_daemon.transport.beats import Beat, encode_beat
from aicbba_daemon.transport.wire import Mission

SCHEDULE = [
    {"at_s": 0.5, "partition": [[0, 1], [2, 3]]},
    {"at_s": 1.0, "drop": 0.2},
    {"at_s": 2.0, "heal": True},
    {"at_s": 3.0, "latency_ms": 20.0},
]


def test_a_child_carries_its_parents_schedule_rebased_to_its_own_receipt():
    """Each agent times a schedule from its receipt: what already happened is collapsed into what
    is in force at 0, the rest keeps its moment (before, a child played the whole schedule again)."""
    assert rebase_schedule(SCHEDULE, 0.2) == [{**e, "at_s": e["at_s"] - 0.2} for e in SCHEDULE]
    assert rebase_schedule(SCHEDULE, 1.5) == [
        {"at_s": 0.0, "drop": 0.2},
        {"at_s": 0.0, "partition": [[0, 1], [2, 3]]},
        {"at_s": 0.5, "heal": True},
        {"at_s": 1.5, "latency_ms": 20.0},
    ]
    assert rebase_schedule(SCHEDULE, 9.0) == [{"at_s": 0.0, "drop": 0.2, "latency_ms": 20.0}]
    scn = generate("uniform", 4, 5, seed=0)
    parent = Mission(mission_id="m", scenario=scn.to_json(), fault={"drop": 0.1, "schedule": SCHEDULE})
    assert child_mission(parent).fault == parent.fault, "no schedule given: the parent's as it is"
    child = child_mission(parent, cancel=["t0"], schedule=rebase_schedule(SCHEDULE, 9.0))
    assert child.fault == {"drop": 0.1, "schedule": [{"at_s": 0.0, "drop": 0.2, "latency_ms": 20.0}]}
    assert "schedule" not in child_mission(parent, schedule=[]).fault


def test_a_partition_event_is_a_child_whose_schedule_starts_split_and_a_heal_one_without():
    scn = generate("uniform", 4, 5, seed=0)
    parent = Mission(mission_id="m", scenario=scn.to_json(), fault={"schedule": SCHEDULE[1:2]})
    sides = sides_of((("a2", "a0"),), scn.agent_ids)
    assert sides == {"a0": 0, "a2": 0, "a1": 1, "a3": 1}, "the unnamed agents are one more side"
    split = split_schedule(parent, 0.4, sides)
    assert split == [{"at_s": 0.0, "partition": [[0, 2], [1, 3]]}, {"at_s": 0.6, "drop": 0.2}]
    healed = Mission(mission_id="m2", scenario=scn.to_json(), fault={"schedule": split})
    assert split_schedule(healed, 1.0, None) == [{"at_s": 0.0, "drop": 0.2}]
    with pytest.raises(ValueError, match="partition: unknown agent 'a9'"):
        sides_of((("a9",),), scn.agent_ids)
    (ev, heal) = parse_events({"event": [{"at_s": 1, "partition": "a0,a2|a1,a3"}, {"at_s": 2, "heal": True}]})
    assert ev.args == (("a0", "a2"), ("a1", "a3")) and heal.kind == "heal"
    for bad, field in ((["a0"], "partition"), (False, "heal")):
        with pytest.raises(ValueError, match=f"event\\[0\\].{field}"):
            parse_events({"event": [{"at_s": 1, field: bad}]})


def test_a_partition_at_receipt_holds_before_the_first_tick_and_is_not_waited_for():
    """A child mission that starts split must drop the other side's words from its receipt on (the
    bids its agents said before it read the mission are replayed at once), and its first plan
    must not wait for a full bid from an agent it cannot hear (it would wait until the heal).
    Both failed before: the schedule was applied at the first tick only, and every agent with a
    token was waited for."""
    scn = generate("uniform", 4, 5, seed=0)
    fault = {"schedule": [{"at_s": 0.0, "partition": [[0, 1], [2, 3]]}]}
    run = MissionRun(Mission(mission_id="m", scenario=scn.to_json()), scn, 0, "H2", fault, set(scn.agent_ids), 0.0)
    assert run.session.group == frozenset({0, 1})
    counters: Counter[str] = Counter()
    run.hear_beat(2, encode_beat(Beat(mission_id="m", sender=2, digest="d" * 16, rev=1, stamp=5)), 0.01, counters)
    assert counters["partitioned"] == 1 and 2 not in run.session.nb_digest
    assert run.unseen({"a0", "a1", "a2", "a3"}), "a1 is on its side and not heard yet"
    run.session.nb_digest[1] = (run.session.own_digest(), 0.0)
    assert not run.unseen({"a0", "a1", "a2", "a3"}), "a2 and a3 are across the partition"


def _row(plan, digest="d", agreed=True, state="live"):
    return {"state": state, "plan": plan, "agreed": agreed, "digest": digest}


def test_each_side_agrees_on_its_own_and_a_task_may_be_held_on_both():
    sides = {"a0": 0, "a1": 0, "a2": 1, "a3": 1}
    view = {
        "mission": "m",
        "conflicts": ["t1"],
        "agents": {"a0": _row(["t1"]), "a1": _row(["t2"]), "a2": _row(["t1"], "e"), "a3": _row([], "e")},
    }
    assert side_conflicts(view, sides) == [] and sides_took(view, "m", sides)
    assert not sides_took(view, "m", None), "the swarm as one has not agreed"
    view["agents"]["a1"] = _row(["t1"])
    assert side_conflicts(view, sides) == ["t1"] and not sides_took(view, "m", sides)
    view["agents"]["a1"] = _row(["t2"], "f")
    assert not sides_took(view, "m", sides), "two digests on one side"
    view["agents"]["a1"] = _row(["t2"], agreed=False)
    assert not sides_took(view, "m", sides)
    view["agents"]["a1"] = _row(["t2"], state="gone")
    assert sides_took(view, "m", sides) and not sides_took(view, "m2", sides)


def test_a_child_mission_goes_on_timing_each_agents_silence():
    """Agent a3 (its token present) fell silent at 1.0 s; a task event's child arrives at 1.2 s.
    Its silence is timed from its last heartbeat, not from the child's receipt: it is released
    once the heartbeat timeout passed (1.5 s), as in the parent. Before, every child counted each
    agent live for two timeouts again, so a hung agent (or one across a partition) kept its tasks
    while task events came every 3 s."""
    scn = generate("uniform", 4, 5, seed=0)
    ids = set(scn.agent_ids)
    parent_m = Mission(mission_id="m", scenario=scn.to_json(), dead_ms=1500.0)
    parent = MissionRun(parent_m, scn, 0, "H2", {}, ids, 0.0)
    for t in (0.0, 0.5, 1.0):
        for k in (1, 2, 3):
            parent.session.beat(k, t)
        parent.session.sweep(t)
    for t in (1.1, 1.2):
        for k in (1, 2):
            parent.session.beat(k, t)
        parent.session.sweep(t)
    child_m = child_mission(parent_m, add=[{"id": "n1", "position": [5, 5], "reward": 10.0}])
    child = MissionRun(child_m, scenario_from_dict(child_m.scenario), 0, "H2", {}, ids, 1.2)
    assert child.inherit(parent)
    departed = []
    for t in (1.6, 2.0, 2.6):
        for k in (1, 2):
            child.session.beat(k, t)
        departed += [(t, k) for k, _ in child.session.sweep(t).departed]
    assert departed == [(2.6, 3)] and 3 in child.session.departed
    assert 3 not in child.session.members.live and {1, 2} <= child.session.members.live
