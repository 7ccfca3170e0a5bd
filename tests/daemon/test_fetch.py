"""A daemon that holds no mission asks the swarm for it at its start and again until it has read
one (``daemon/fetch.py``, docs/live.md): after ``FIRST_GAP_S``, the gap doubling up to
``ASK_AGAIN_S``. An unanswered first ask (the replies lost or late, or a liveliness query that
names no agent, as one just after a session opened can) does not leave it idle. Daemons on the
in-memory bus with a fake clock; the mission lives only in the agents' ``held/<id>``."""

from __future__ import annotations

import pytest
from test_plans import Clock, _run  # the fake clock and the ticking loop of the plan tests

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.daemon.fetch import ASK_AGAIN_S, FIRST_GAP_S, find_mission
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, decode_mission, encode_mission

KEYS = SwarmKeys("asks")


class Unanswered:
    """A transport whose queries get no reply while :attr:`deaf`, and whose liveliness queries
    name no token while :attr:`blind` (every other call passes through); it records each query
    with the time it was made."""

    def __init__(self, inner, clock: Clock) -> None:
        self.inner, self.clock, self.deaf, self.blind, self.fetches = inner, clock, True, True, []

    def fetch(self, key_expr: str, timeout_s: float = 1.0) -> list[bytes]:
        self.fetches.append((self.clock.t, key_expr))
        return [] if self.deaf else self.inner.fetch(key_expr, timeout_s)

    def live_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        return [] if self.blind else self.inner.live_tokens(key_expr, timeout_s)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def test_a_daemon_whose_asks_went_unanswered_asks_again_and_runs_the_live_mission() -> None:
    scn = generate("uniform", 3, 9, seed=4)
    bus, clock = MemoryBus(), Clock()
    mk = lambda aid, t: AgentDaemon(AgentConfig(id=aid, swarm=KEYS.swarm), t, clock=clock, wall=lambda: clock.t)  # noqa: E731
    first = [mk(aid, bus.open()) for aid in scn.agent_ids[:2]]
    reader = bus.open()
    late_t = Unanswered(bus.open(), clock)
    try:
        for d in first:
            d.start()
        mission = Mission(mission_id="m1", scenario=scn.to_json(), heuristic="H2", settle_ms=200.0, dead_ms=60_000.0)
        reader.put(KEYS.mission, encode_mission(mission))  # then gone: only the agents hold it
        _run(clock, first, 1.0)
        assert [decode_mission(p).mission_id for p in find_mission(reader, KEYS, "x")] == ["m1"]
        late = mk(scn.agent_ids[2], late_t)
        t0 = clock.t
        late.start()
        assert [k for _, k in late_t.fetches] == [KEYS.mission]  # the query named no agent to ask
        _run(clock, [*first, late], 3.9)  # deaf: every ask goes unanswered
        assert late.run_ is None
        asks = [t - t0 for t, k in late_t.fetches if k == KEYS.mission]
        gaps = [b - a for a, b in zip(asks, asks[1:])]
        want = [FIRST_GAP_S, 2 * FIRST_GAP_S, 4 * FIRST_GAP_S, ASK_AGAIN_S]
        assert gaps == pytest.approx(want, abs=0.021), asks
        held = {k for _, k in late_t.fetches if k != KEYS.mission}
        assert held == {KEYS.held("a0"), KEYS.held("a1")}  # the agents its own token watch saw
        late_t.deaf = False  # still blind: the agents to ask come from its token watch
        _run(clock, [*first, late], ASK_AGAIN_S)
        assert late.run_ is not None and late.run_.mission.mission_id == "m1"
        count = len(late_t.fetches)
        _run(clock, [*first, late], 2 * ASK_AGAIN_S)
        assert len(late_t.fetches) == count  # a daemon that read a mission asks no more
        digests = {d.run_.session.own_digest() for d in [*first, late]}
        assert all(d.run_.settled for d in [*first, late]) and len(digests) == 1
        assert late.plans.plan is not None and late.plans.plan.agreed and late.plans.plan.mission == "m1"
    finally:
        for t in (*[d.transport for d in first], late_t, reader):
            t.close()


def test_a_daemon_restarted_after_task_events_takes_the_child_mission_from_held_and_agrees() -> None:
    """The in-memory twin of the Zenoh restart test (tests/daemon/test_task_events.py): after a
    task event and a robot's ``done``, with no orchestrator serving any mission, an agent's daemon
    is killed (its transport closed: its token vanishes) and a fresh daemon of its id starts. It
    reads the child mission from a live agent's ``held/<id>``, publishes an agreed plan of it, and
    every agent agrees on one digest with no task in two paths."""
    from dataclasses import replace

    from test_agent_hardening import EPOCH, TickedSwarm
    from test_agent_hardening import KEYS as KEYS_H

    from aicbba_daemon.daemon.tasks import child_mission
    from aicbba_daemon.transport.plans import Progress, encode_progress

    sw = TickedSwarm(generate("uniform", 4, 12, seed=8))
    sw.converge()
    sw.payload = None  # the orchestrator exited: its queryable answers nothing
    task = {"id": "n1", "position": [50.0, 50.0], "reward": 80.0}
    sw.publish(replace(child_mission(sw.mission, add=[task], replan="full"), mission_id="m2"))
    sw.payload = None
    sw.run(0.1)
    assert all(x.run_.mission.mission_id == "m2" for x in sw.daemons.values())
    sw.converge()
    aid, d = next((a, d) for a, d in sw.daemons.items() if d.run_.state.path)
    tid = d.run_.scn.task_ids[d.run_.state.path[0]]
    for event in ("started", "done"):
        sw.orch.put(KEYS_H.progress(aid), encode_progress(Progress(agent=aid, mission="m2", event=event, task=tid)))
        sw.run(0.05)
    sw.converge()
    victim = next(a for a in reversed(sw.scn.agent_ids) if a != aid)
    sw.daemons.pop(victim).transport.close()
    sw.run(2.0)  # the others release it
    fresh = AgentDaemon(
        AgentConfig(id=victim, swarm=KEYS_H.swarm), sw.bus.open(), clock=sw.clock, wall=lambda: EPOCH + sw.clock.t
    )
    fresh.start()
    sw.daemons[victim] = fresh
    sw.converge()
    assert fresh.run_.mission.mission_id == "m2"
    sw.run(0.5)
    plan = fresh.plans.plan
    assert plan is not None and plan.mission == "m2" and plan.agreed
    digests = {x.run_.session.own_digest() for x in sw.daemons.values()}
    assert len(digests) == 1 and plan.digest in digests
    paths = [x.run_.scn.task_ids[j] for x in sw.daemons.values() for j in x.run_.state.path]
    assert len(paths) == len(set(paths))  # no task in two paths
    mine = sw.daemons[aid].plans.plan
    assert mine is not None and tid in mine.done and mine.finished[tid] == aid  # the done task stays its doer's
    assert plan.finished.get(tid) == aid  # and the restarted agent learnt it from the others' bids
