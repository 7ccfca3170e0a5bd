"""A daemon that holds no mission asks the swarm for it at its start and again every
``ASK_AGAIN_S`` until it has read one (``daemon/fetch.py``, docs/live.md): an unanswered first
ask (the replies lost, or later than the query's timeout) does not leave it idle. Daemons on the
in-memory bus with a fake clock; the mission lives only in the agents' ``held/<id>``."""

from __future__ import annotations

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.daemon.fetch import ASK_AGAIN_S, find_mission
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, decode_mission, encode_mission

KEYS = SwarmKeys("asks")


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


class Unanswered:
    """A transport whose queries get no reply while :attr:`deaf` (every other call passes through)."""

    def __init__(self, inner) -> None:
        self.inner, self.deaf, self.fetches = inner, True, []

    def fetch(self, key_expr: str, timeout_s: float = 1.0) -> list[bytes]:
        self.fetches.append(key_expr)
        return [] if self.deaf else self.inner.fetch(key_expr, timeout_s)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def _run(clock: Clock, daemons: list[AgentDaemon], seconds: float) -> None:
    end = clock.t + seconds
    while clock.t < end:
        for d in daemons:
            d.tick(0)
        clock.t += 0.01


def test_a_daemon_whose_first_ask_went_unanswered_asks_again_and_runs_the_live_mission() -> None:
    scn = generate("uniform", 3, 9, seed=4)
    bus, clock = MemoryBus(), Clock()
    mk = lambda aid, t: AgentDaemon(AgentConfig(id=aid, swarm=KEYS.swarm), t, clock=clock, wall=lambda: clock.t)  # noqa: E731
    first = [mk(aid, bus.open()) for aid in scn.agent_ids[:2]]
    reader = bus.open()
    late_t = Unanswered(bus.open())
    try:
        for d in first:
            d.start()
        mission = Mission(mission_id="m1", scenario=scn.to_json(), heuristic="H2", settle_ms=200.0, dead_ms=60_000.0)
        reader.put(KEYS.mission, encode_mission(mission))  # then gone: only the agents hold it
        _run(clock, first, 1.0)
        assert [decode_mission(p).mission_id for p in find_mission(reader, KEYS, "x")] == ["m1"]
        late = mk(scn.agent_ids[2], late_t)
        late.start()
        asked = len(late_t.fetches)
        assert asked == 3 and late_t.fetches[1:] == [KEYS.held("a0"), KEYS.held("a1")]  # mission, then two agents
        late_t.deaf = False
        _run(clock, [*first, late], ASK_AGAIN_S - 0.05)
        assert late.run_ is None and len(late_t.fetches) == asked  # not asked again before ASK_AGAIN_S
        _run(clock, [*first, late], 2.0)
        assert late.run_ is not None and late.run_.mission.mission_id == "m1"
        assert len(late_t.fetches) == asked + 2  # asked once more (mission, held/a0), then never again
        digests = {d.run_.session.own_digest() for d in [*first, late]}
        assert all(d.run_.settled for d in [*first, late]) and len(digests) == 1
        assert late.plans.plan is not None and late.plans.plan.agreed and late.plans.plan.mission == "m1"
    finally:
        for t in (*[d.transport for d in first], late_t, reader):
            t.close()
