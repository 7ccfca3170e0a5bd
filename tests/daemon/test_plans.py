"""Plans for any client: each daemon puts ``plan/<id>`` when what its plan says changed, with a
rising revision; a late reader gets the latest plan and the mission the agent holds from the
agent's queryables (docs/protocol.md, "plan"). Daemons on the in-memory bus with a fake clock."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.plans import MAX_PLAN_BYTES, Plan, PlannedTask, decode_plan, encode_plan
from aicbba_daemon.transport.wire import Mission, WireError, decode_mission, encode_mission

KEYS = SwarmKeys("plans")
KEYS_H = SwarmKeys("hard")  # the swarm of test_agent_hardening.TickedSwarm


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def _swarm(n: int = 3, m: int = 9, seed: int = 2):
    scn = generate("uniform", n, m, seed=seed)
    bus, clock = MemoryBus(), Clock()
    daemons = [
        AgentDaemon(AgentConfig(id=aid, swarm=KEYS.swarm), bus.open(), clock=clock, wall=lambda: clock.t)
        for aid in scn.agent_ids
    ]
    reader = bus.open()
    plans: list[Plan] = []
    reader.subscribe(KEYS.plan(), lambda key, p: plans.append(decode_plan(p, agent=SwarmKeys.last_chunk(key))))
    for d in daemons:
        d.start()
    mission = Mission(mission_id="m1", scenario=scn.to_json(), heuristic="H2", settle_ms=200.0, dead_ms=60_000.0)
    reader.put(KEYS.mission, encode_mission(mission))
    return scn, clock, daemons, reader, plans


def _run(clock: Clock, daemons: list[AgentDaemon], seconds: float) -> None:
    end = clock.t + seconds
    while clock.t < end:
        for d in daemons:
            d.tick(0)
        clock.t += 0.01


def test_plans_follow_the_agreed_paths_and_are_put_only_on_change() -> None:
    scn, clock, daemons, reader, plans = _swarm()
    try:
        _run(clock, daemons, 2.0)
        assert all(d.run_.settled for d in daemons)
        latest = {p.agent: p for p in plans}
        assert set(latest) == set(scn.agent_ids)
        for d in daemons:
            plan = latest[d.config.id]
            assert plan.agreed and plan.mission == "m1"
            assert [t.id for t in plan.tasks] == [scn.tasks[j].id for j in d.run_.state.path]
            assert all(t.state == "planned" for t in plan.tasks)
            j = d.run_.state.path[0] if d.run_.state.path else None
            if j is not None:
                assert plan.tasks[0].position == tuple(scn.tasks[j].position)
                assert plan.tasks[0].reward == scn.tasks[j].reward
        owned = [t.id for p in latest.values() for t in p.tasks]
        assert len(owned) == len(set(owned))  # a task in at most one plan
        for aid in scn.agent_ids:  # each agent's revisions rise with each plan it put
            revs = [p.revision for p in plans if p.agent == aid]
            assert revs == sorted(set(revs)) and revs[0] >= 10_000  # wall-clock ms (the fake wall starts at 10 s)
        count = len(plans)
        _run(clock, daemons, 1.0)  # agreed and quiet: nothing changes, no plan is put again
        assert len(plans) == count
        assert sum(d.counters["plans_sent"] for d in daemons) == count
    finally:
        for d in daemons:
            d.transport.close()
        reader.close()


def test_a_late_reader_gets_the_latest_plan_and_the_held_mission_from_the_agent() -> None:
    scn, clock, daemons, reader, plans = _swarm()
    try:
        _run(clock, daemons, 2.0)
        fetched = [decode_plan(p) for p in reader.fetch(KEYS.plan("a1"))]
        assert fetched == [p for p in plans if p.agent == "a1"][-1:]
        (held,) = reader.fetch(KEYS.held("a2"))
        assert decode_mission(held).mission_id == "m1"
        assert decode_mission(held).scenario == scn.to_json()
    finally:
        for d in daemons:
            d.transport.close()
        reader.close()


def test_a_plan_round_trips_and_bad_plans_are_refused_naming_the_field() -> None:
    plan = Plan(
        agent="a1", mission="m1", revision=3, agreed=True, digest="d" * 16, tasks=(PlannedTask("t1", (1.0, 2.0), 5.0),)
    )
    data = encode_plan(plan)
    assert decode_plan(data, agent="a1") == plan
    assert json.loads(data)["tasks"][0] == {"id": "t1", "position": [1.0, 2.0], "reward": 5.0, "state": "planned"}
    obj = json.loads(data)

    def bad(**change: object) -> str:
        with pytest.raises(WireError) as exc:
            decode_plan(json.dumps({**obj, **change}).encode())
        return str(exc.value)

    assert bad(revision=0).startswith("revision")
    assert bad(revision=True).startswith("revision")
    assert bad(agreed="yes").startswith("agreed")
    assert bad(v=2).startswith("v:")
    assert bad(tasks=[{"id": "t1", "position": [1, 2], "reward": 1, "state": "done"}]).startswith("tasks[0].state")
    assert bad(tasks=[{"id": "t1", "position": [], "reward": 1, "state": "planned"}]).startswith("tasks[0].position")
    assert bad(tasks=[obj["tasks"][0], obj["tasks"][0]]).startswith("tasks: an id appears twice")
    assert bad(agent="").startswith("agent")
    with pytest.raises(WireError, match="agent: 'a1' does not match"):
        decode_plan(data, agent="a2")
    with pytest.raises(WireError, match="not JSON"):
        decode_plan(b"\xff{")
    with pytest.raises(WireError, match="over the cap"):
        decode_plan(b" " * (MAX_PLAN_BYTES + 1))
    assert bad(at=[1, "x"]).startswith("at")
    assert bad(energy=-1).startswith("energy")
    there = replace(plan, at=(3.0, 4.0), energy=180.0)
    assert decode_plan(encode_plan(there)) == there


def test_progress_messages_round_trip_and_bad_ones_are_refused_naming_the_field() -> None:
    from aicbba_daemon.transport.plans import MAX_PROGRESS_BYTES, Progress, decode_progress, encode_progress

    for p in (
        Progress(agent="a1", mission="m1", event="started", task="t1"),
        Progress(agent="a1", mission="m1", event="failed", task="t1", reason="blocked"),
        Progress(agent="a1", mission="m1", event="report", position=(3.0, 4.0), energy=180.0),
        Progress(agent="a1", mission="m1", event="report", position=(3.0, 4.0, 1.0), energy=None),
    ):
        assert decode_progress(encode_progress(p), agent="a1") == p
    obj = json.loads(encode_progress(Progress(agent="a1", mission="m1", event="report", position=(1.0, 2.0))))

    def bad(**change: object) -> str:
        with pytest.raises(WireError) as exc:
            decode_progress(json.dumps({**obj, **change}).encode(), agent="a1")
        return str(exc.value)

    assert bad(position=[]).startswith("position")
    assert bad(position=[1, 2, 3, 4]).startswith("position")
    assert bad(position=[1, True]).startswith("position")
    assert bad(energy=-0.5).startswith("energy")
    assert bad(energy="full").startswith("energy")
    assert bad(event="teleport").startswith("event")
    assert bad(agent="a2").startswith("agent: 'a2' does not match")
    with pytest.raises(WireError, match="over the cap"):
        decode_progress(b" " * (MAX_PROGRESS_BYTES + 1), agent="a1")


def test_a_child_mission_carries_the_agents_state_and_early_beats_are_heard_once_it_is_read() -> None:
    """A child of the running mission (a task added, one cancelled) is carried, not restarted:
    every agent keeps the tasks it held that stayed (``keep``), the views agree again, the
    cancelled task is in no plan. A beat of the child that reached an agent before the child
    did is handed to it once it reads the child (its neighbour's digest is known at once)."""
    from test_agent_hardening import TickedSwarm

    from aicbba_daemon.daemon.tasks import child_mission
    from aicbba_daemon.transport.beats import Beat, encode_beat

    sw = TickedSwarm(generate("uniform", 3, 9, seed=3))
    sw.converge()
    before = {a: [sw.scn.task_ids[j] for j in d.run_.state.path] for a, d in sw.daemons.items()}
    gone = next(p[0] for p in before.values() if p)
    task = {"id": "new", "position": [50.0, 50.0], "reward": 40.0}
    child = replace(child_mission(sw.mission, add=[task], cancel=[gone]), mission_id="m2")
    early = encode_beat(Beat(mission_id="m2", sender=1, digest="0123456789abcdef", rev=0, stamp=0))
    sw.orch.put(KEYS_H.beat("a1"), early)
    a0 = sw.daemons["a0"]
    steps_before = a0.run_.state.steps
    a0.tick(0)  # held: a beat of a mission a0 has not read
    sw.publish(child)
    a0.tick(0)
    assert a0.run_.mission.mission_id == "m2" and a0.run_.session.nb_digest[1][0] == "0123456789abcdef"
    assert a0.run_.state.steps > steps_before  # carried: the step count goes on (a fresh run starts at 0)
    sw.converge()
    paths = {a: [d.run_.scn.task_ids[j] for j in d.run_.state.path] for a, d in sw.daemons.items()}
    held = [t for p in paths.values() for t in p]
    assert gone not in held and held.count("new") <= 1 and len(held) == len(set(held))
    moved = [t for a, p in before.items() for t in p if t != gone and t not in paths[a]]
    assert moved == []  # keep: on this seed every task that stayed keeps its owner


def test_a_robots_started_task_is_locked_shown_executing_and_failed_frees_it() -> None:
    """Progress on ``progress/<id>`` (the robot's key): ``started`` locks the task (first in the
    path, executing in the plan, held by the agent in every view), ``failed`` gives it to the
    others; a progress of another mission, an unknown task or one on another agent's key changes
    nothing and is counted."""
    from test_agent_hardening import TickedSwarm

    from aicbba_daemon.session.progress import LOCK_BID
    from aicbba_daemon.transport.plans import Progress, encode_progress

    sw = TickedSwarm(generate("uniform", 3, 9, seed=3))
    plans: list[Plan] = []
    sw.orch.subscribe(KEYS_H.plan(), lambda k, p: plans.append(decode_plan(p)))
    sw.converge()
    aid, d = next((a, d) for a, d in sw.daemons.items() if len(d.run_.state.path) >= 2)
    j = d.run_.state.path[-1]
    tid = sw.scn.task_ids[j]

    def put(event: str, task: str = tid, mission: str = "m1", on: str = aid) -> None:
        msg = Progress(agent=on, mission=mission, event=event, task=task)
        sw.orch.put(KEYS_H.progress(on), encode_progress(msg))
        sw.run(0.05)

    put("started", mission="m0")
    put("started", task="nope")
    assert d.counters["progress_refused"] == 2 and not d.run_.session.locked
    put("started")
    sw.converge()
    assert d.counters["progress_started"] == 1 and d.run_.state.path[0] == j
    assert all(x.run_.state.z[j] == d.run_.index for x in sw.daemons.values())
    claims = {float(x.run_.state.y[j]) for x in sw.daemons.values()}
    assert len(claims) == 1 and claims.pop() >= LOCK_BID  # the lock's claim, the same in every view
    mine = [p for p in plans if p.agent == aid][-1]
    assert mine.tasks[0].id == tid and mine.tasks[0].state == "executing" and mine.agreed
    put("done", task=sw.scn.task_ids[d.run_.state.path[1]])  # not executing: refused
    assert d.counters["progress_refused"] == 3
    put("failed")
    sw.converge()
    assert d.counters["progress_failed"] == 1 and j not in d.run_.state.path
    assert all(x.run_.state.z[j] != d.run_.index for x in sw.daemons.values())
    other = next(a for a in sw.daemons if a != aid)
    sw.orch.put(KEYS_H.progress(other), encode_progress(Progress(agent=aid, mission="m1", event="started", task=tid)))
    sw.run(0.05)
    c = sw.daemons[other].counters  # a progress naming another agent than its key's: refused, counted on the key
    assert c[f"invalid_progress/{other}"] == 1 and not sw.daemons[other].run_.session.locked


def test_a_done_task_is_banked_listed_done_everywhere_and_survives_its_agents_departure() -> None:
    from test_agent_hardening import TickedSwarm

    from aicbba_daemon.daemon.live_view import SwarmWatch
    from aicbba_daemon.transport.plans import Progress, encode_progress

    sw = TickedSwarm(generate("uniform", 3, 9, seed=5))
    plans: dict[str, Plan] = {}
    sw.orch.subscribe(KEYS_H.plan(), lambda k, p: plans.__setitem__(SwarmKeys.last_chunk(k), decode_plan(p)))
    sw.converge()
    aid, d = next((a, d) for a, d in sw.daemons.items() if d.run_.state.path)
    j = d.run_.state.path[0]
    tid = sw.scn.task_ids[j]
    for event in ("started", "done"):
        sw.orch.put(KEYS_H.progress(aid), encode_progress(Progress(agent=aid, mission="m1", event=event, task=tid)))
        sw.run(0.05)
    sw.converge()
    mine = plans[aid]
    assert tid in mine.done and tid not in [t.id for t in mine.tasks] and mine.banked == sw.scn.tasks[j].reward
    assert all(p.finished.get(tid) == aid for p in plans.values())  # every agent knows it finished
    watch = SwarmWatch(sw.orch, KEYS_H, clock=sw.clock).start()
    view = watch.view()
    assert view["tasks"][tid] == {"owner": aid, "state": "done", "holders": [aid]}
    sw.daemons.pop(aid).transport.close()  # it departs: token gone, its tasks released, not this one
    sw.run(1.0)
    sw.converge()
    assert all(x.run_.state.z[j] == d.run_.index for x in sw.daemons.values())
    assert all(tid not in [t.id for t in plans[a].tasks] for a in sw.daemons)


def test_a_robots_report_moves_its_plan_to_where_it_is_and_cuts_what_no_longer_fits() -> None:
    """A ``report`` on ``progress/<id>``: the plan carries the position and energy, the agent's
    tasks that no longer fit from there go to the others (every view agrees), and a report of
    another dimension is refused and changes nothing."""
    import numpy as np
    from test_agent_hardening import TickedSwarm

    from aicbba_daemon.core.model import relocated
    from aicbba_daemon.core.scoring import path_problems
    from aicbba_daemon.transport.plans import Progress, encode_progress

    sw = TickedSwarm(generate("uniform", 3, 9, seed=3))
    plans: dict[str, Plan] = {}
    sw.orch.subscribe(KEYS_H.plan(), lambda k, p: plans.__setitem__(SwarmKeys.last_chunk(k), decode_plan(p)))
    sw.converge()
    aid, d = max(sw.daemons.items(), key=lambda kv: len(kv[1].run_.state.path))
    path, i = list(d.run_.state.path), d.run_.index
    assert len(path) >= 2
    first = np.array(sw.scn.tasks[path[0]].position)
    home = sw.scn.problem.end[i]
    energy = float(np.linalg.norm(first - home)) * 1.01  # at its first task, with just enough to get home

    def put(pos: tuple[float, ...], left: float) -> None:
        msg = Progress(agent=aid, mission="m1", event="report", position=pos, energy=left)
        sw.orch.put(KEYS_H.progress(aid), encode_progress(msg))
        sw.run(0.05)

    put((1.0, 2.0, 3.0), energy)
    assert d.counters["progress_refused"] == 1 and d.run_.session.reported is None
    put(tuple(first), energy)
    sw.converge()
    assert d.counters["progress_report"] == 1
    mine = plans[aid]
    assert mine.at == tuple(first) and mine.energy == energy and mine.agreed
    kept = [sw.scn.task_index[t.id] for t in mine.tasks]
    seen = relocated(sw.scn.problem, i, tuple(first), energy)
    assert path_problems(seen, i, path) != []  # the old path no longer fits from there
    assert kept != path and path_problems(seen, i, kept) == []  # the new one does
    assert all(np.array_equal(x.run_.state.z, d.run_.state.z) for x in sw.daemons.values())  # one view


def test_a_departed_agents_executing_task_goes_to_another_only_after_the_takeover_delay() -> None:
    """An agent whose robot executes a task departs (its daemon closed: token gone): the others
    free its other tasks at once and the executing one after one heartbeat timeout (dead_ms),
    then one of them takes it."""
    from test_agent_hardening import TickedSwarm

    from aicbba_daemon.transport.plans import Progress, encode_progress

    sw = TickedSwarm(generate("uniform", 3, 9, seed=3), dead_ms=1000.0)
    sw.converge()
    aid, d = max(sw.daemons.items(), key=lambda kv: len(kv[1].run_.state.path))
    path, i = list(d.run_.state.path), d.run_.index
    assert len(path) >= 2
    tid = sw.scn.task_ids[path[-1]]
    sw.orch.put(KEYS_H.progress(aid), encode_progress(Progress(agent=aid, mission="m1", event="started", task=tid)))
    sw.run(0.05)
    sw.converge()
    j = sw.scn.task_index[tid]
    sw.daemons.pop(aid).transport.close()  # token gone at once
    sw.run(0.3)
    views = [x.run_.state for x in sw.daemons.values()]
    assert all(v.z[j] == i for v in views)  # still its robot's
    assert all(v.z[t] != i for v in views for t in path if t != j)  # the rest freed at once
    sw.run(1.0)
    sw.converge()
    views = [x.run_.state for x in sw.daemons.values()]
    assert all(v.z[j] == views[0].z[j] != i for v in views)  # taken over by one of the others
