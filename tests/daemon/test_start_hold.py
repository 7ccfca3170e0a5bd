"""Starts on hold (docs/live.md): while an agent of the mission is silent (its token up, no beat
within its timeout) for less than the takeover delay, it may be cut off rather than gone, so the
plans say ``hold``, the agents refuse a robot's ``started`` and the robot client raises; once the
delay ran out, or when the agent's token is gone (a killed process), starts go on. Plans say
``agreed`` without waiting a quiet time. Daemons on the in-memory bus with a fake clock."""

from __future__ import annotations

import pytest
from test_agent_hardening import KEYS, TickedSwarm  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.client import Robot, StartsOnHold
from aicbba_daemon.core.generate import generate
from aicbba_daemon.session.hold import starts_held_until
from aicbba_daemon.session.membership import Membership
from aicbba_daemon.transport.plans import Plan, Progress, decode_plan, encode_plan, encode_progress

DEAD_S = 0.5  # TickedSwarm's dead_ms; the daemons' takeover delay is one heartbeat timeout


def _swarm() -> tuple[TickedSwarm, dict[str, list[Plan]]]:
    sw = TickedSwarm(generate("uniform", 3, 9, seed=3), dead_ms=DEAD_S * 1000)
    plans: dict[str, list[Plan]] = {}
    sw.orch.subscribe(KEYS.plan(), lambda k, p: plans.setdefault(KEYS.last_chunk(k), []).append(decode_plan(p)))
    sw.converge()
    return sw, plans


def _start(sw: TickedSwarm, aid: str, task: str) -> None:
    sw.orch.put(KEYS.progress(aid), encode_progress(Progress(agent=aid, mission="m1", event="started", task=task)))


def test_a_silent_agent_holds_starts_for_the_takeover_delay_then_they_go_on() -> None:
    sw, plans = _swarm()
    hung = "a2"
    aid, d = next((a, x) for a, x in sw.daemons.items() if a != hung and x.run_.state.path)
    task = sw.scn.task_ids[d.run_.state.path[0]]
    assert not plans[aid][-1].hold
    sw.run(DEAD_S * 1.5, skip=(hung,))  # a2 hangs: token up, no beats; found silent, released
    assert d.run_.session.members.token[2] and 2 not in d.run_.session.members.live
    assert plans[aid][-1].hold and d.run_.session.starts_on_hold(sw.clock.t)
    refused = d.counters["progress_refused"]
    _start(sw, aid, task)
    sw.run(0.05, skip=(hung,))
    assert d.counters["progress_refused"] == refused + 1 and not d.run_.session.locked
    sw.run(DEAD_S, skip=(hung,))  # silent for longer than its timeout plus the takeover delay
    assert not plans[aid][-1].hold  # a new plan says so, without news from anyone
    task = sw.scn.task_ids[d.run_.state.path[0]]
    _start(sw, aid, task)
    sw.run(0.05, skip=(hung,))
    assert d.counters["progress_started"] == 1 and sw.scn.task_index[task] in d.run_.session.locked


def test_an_agent_whose_token_is_gone_holds_nothing() -> None:
    sw, plans = _swarm()
    sw.daemons.pop("a2").transport.close()  # killed: token gone at once
    sw.run(0.3)
    sw.converge()
    assert all(not p[-1].hold for a, p in plans.items() if a != "a2")
    aid, d = next((a, x) for a, x in sw.daemons.items() if x.run_.state.path)
    _start(sw, aid, sw.scn.task_ids[d.run_.state.path[0]])
    sw.run(0.05)
    assert d.counters["progress_started"] == 1


def test_the_robot_client_raises_while_its_plan_holds_starts() -> None:
    sw, plans = _swarm()
    aid, d = next((a, x) for a, x in sw.daemons.items() if a != "a2" and x.run_.state.path)
    sw.run(DEAD_S * 1.5, skip=("a2",))
    assert plans[aid][-1].hold
    robot = Robot(aid, swarm=KEYS.swarm, transport=sw.bus.open())
    try:
        with pytest.raises(StartsOnHold, match=f"agent '{aid}' holds starts"):
            robot.started(sw.scn.task_ids[d.run_.state.path[0]], timeout=0.5)
    finally:
        robot.close()


def test_plans_say_agreed_without_waiting_a_quiet_time() -> None:
    """settle_ms of 60 s: the plans say agreed as soon as every live neighbour was heard with the
    agent's own digest (the orchestrator's settled statuses still wait the quiet time)."""
    sw = TickedSwarm(generate("uniform", 3, 9, seed=3), settle_ms=60_000.0)
    plans: dict[str, list[Plan]] = {}
    sw.orch.subscribe(KEYS.plan(), lambda k, p: plans.setdefault(KEYS.last_chunk(k), []).append(decode_plan(p)))
    sw.run(3.0)
    assert set(plans) == set(sw.scn.agent_ids) and all(p[-1].agreed for p in plans.values())
    assert len({p[-1].digest for p in plans.values()}) == 1
    assert not any(d.run_.session.settled for d in sw.daemons.values())


def test_the_hold_lasts_from_a_silent_agents_deadline_for_the_takeover_delay() -> None:
    m = Membership(3, 1.0, since=0.0)
    for k in range(3):
        m.set_token(k, True, 0.0)
        m.beat(k, 0.0)
    m.sweep(0.5)
    assert starts_held_until(m, 0, 2.0) < 0.5  # everyone heard
    m.beat(0, 1.5)
    m.beat(1, 1.5)
    m.sweep(1.6)  # agent 2 silent since its deadline (its first word's: 2 timeouts after 0)
    assert 2 not in m.live and starts_held_until(m, 0, 2.0) == pytest.approx(m.deadline(2) + 2.0)
    assert starts_held_until(m, 0, 0.0) < 0  # no takeover delay: no hold
    m.set_token(2, False, 1.7)
    assert starts_held_until(m, 0, 2.0) < 0  # gone: no hold


def test_a_plan_carries_its_hold_and_a_bad_one_is_refused() -> None:
    plan = Plan(agent="a0", mission="m", revision=3, agreed=True, hold=True, digest="d", tasks=())
    assert decode_plan(encode_plan(plan)) == plan
    doc = encode_plan(plan).replace(b'"hold":true', b'"hold":1')
    with pytest.raises(ValueError, match="^hold: must be true or false"):
        decode_plan(doc)
    old = encode_plan(plan).replace(b'"hold":true,', b"")  # a plan of before: no hold
    assert decode_plan(old).hold is False
