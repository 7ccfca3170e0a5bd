"""The agent daemon under hostile and faulty conditions, deterministic: in-memory transport, one
thread, a fake monotonic clock and wall clock, every daemon ticked in turn.

Covers: the status invariant (path = the tasks z gives the agent) on real runs, fuzzed payloads
through dispatch changing no state, a stranger's out-of-bounds mission, floods, late messages of
an earlier mission, a stalled (SIGSTOP-like) agent, the fault schedule and clock skews.
"""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import BidMessage, digest
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.transport.deltas import Bases
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import (
    Mission,
    WireError,
    decode_assignment,
    decode_bid,
    decode_mission,
    decode_status,
    encode_assignment,
    encode_bid,
    encode_mission,
)

KEYS = SwarmKeys("hard")
EPOCH = 1_800_000_000.0


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class TickedSwarm:
    """Daemons on one memory bus, ticked in turn on a fake clock; the orchestrator's session
    records every status and bid put on the bus."""

    def __init__(self, scn, heuristic="H2", fault=None, mission_id="m1", **mission_kw):
        self.scn, self.bus, self.clock = scn, MemoryBus(), FakeClock()
        self.orch = self.bus.open()
        self.statuses: list[tuple[str, bytes]] = []
        self.bids: list[tuple[float, str, bytes]] = []
        self.orch.subscribe(KEYS.status(), lambda k, p: self.statuses.append((k, p)))
        self.orch.subscribe(KEYS.bid(), lambda k, p: self.bids.append((self.clock.t, k, p)))
        self.beats: list[tuple[float, str, bytes]] = []
        self.orch.subscribe(KEYS.beat(), lambda k, p: self.beats.append((self.clock.t, k, p)))
        self._heuristic, self._fault = heuristic, fault or {}
        self._timing = {"settle_ms": 100.0, "period_ms": 100.0, "dead_ms": 500.0, **mission_kw}
        self.mission = self.next_mission(mission_id)
        self.payload = encode_mission(self.mission)
        self.orch.serve(KEYS.mission, lambda: self.payload)
        self.daemons = {}
        for aid in scn.agent_ids:
            d = AgentDaemon(
                AgentConfig(id=aid, swarm=KEYS.swarm),
                self.bus.open(),
                clock=self.clock,
                wall=lambda aid=aid: EPOCH + self.clock.t,
            )
            d.start()
            self.daemons[aid] = d

    def next_mission(self, mission_id: str, scn=None) -> Mission:
        """A cbba mission of ``scn`` (default: the swarm's scenario) with this swarm's heuristic,
        fault plan and timers."""
        return Mission(
            mission_id=mission_id,
            scenario=(scn or self.scn).to_json(),
            algorithm="cbba",
            heuristic=self._heuristic,
            seed=0,
            fault=self._fault,
            **self._timing,
        )

    def publish(self, mission: Mission) -> None:
        self.mission, self.payload = mission, encode_mission(mission)
        self.orch.put(KEYS.mission, self.payload)

    def run(self, seconds: float, dt: float = 0.01, skip=()) -> None:
        for _ in range(round(seconds / dt)):
            self.clock.t += dt
            for aid, d in self.daemons.items():
                if aid not in skip:
                    d.tick(0)

    def agreed(self, among=None) -> bool:
        runs = [d.run_ for a, d in self.daemons.items() if among is None or a in among]
        return all(r is not None and r.settled for r in runs) and len({digest(r.state) for r in runs}) == 1

    def converge(self, timeout: float = 20.0, among=None, **kw) -> None:
        t0 = self.clock.t
        while not self.agreed(among):
            assert self.clock.t - t0 < timeout, "no agreement"
            self.run(0.1, **kw)

    def state(self, aid: str):
        return self.daemons[aid].run_.state


def owners(state) -> dict[int, int]:
    return {j: int(w) for j, w in enumerate(state.z) if w >= 0}


def check_statuses(sw: TickedSwarm) -> int:
    """Decode every recorded status (decode_status checks digest and path against z) and check
    the invariant again here; the number checked."""
    scn = sw.scn
    for key, payload in sw.statuses:
        st_ = decode_status(payload, mission=sw.mission.mission_id, n_agents=scn.n_agents, n_tasks=scn.n_tasks)
        assert set(st_.path) == set(np.flatnonzero(st_.z == st_.index).tolist())
        assert st_.agent == SwarmKeys.last_chunk(key)
    return len(sw.statuses)


@pytest.mark.parametrize(
    "heuristic, fault, seed",
    [
        ("H2", {}, 3),
        ("H1", {"drop": 0.3, "latency_ms": 20.0, "jitter_ms": 10.0, "duplicate": 0.2, "seed": 5}, 4),
        ("H4", {"drop": 0.2, "seed": 1}, 7),
    ],
)
def test_status_path_equals_own_winners_at_every_status(heuristic, fault, seed):
    """On real runs (faults, a departure and the re-auction after it) every status published
    holds exactly the tasks its z gives the agent, with the digest of its (y, z)."""
    sw = TickedSwarm(generate("uniform", 5, 15, seed=seed), heuristic, fault)
    sw.converge()
    sw.run(0.5)
    sw.daemons["a1"].transport.close()
    del sw.daemons["a1"]
    sw.run(1.0)
    sw.converge()
    assert all(d.run_.session.departed == {1} for d in sw.daemons.values())
    # statuses are sent on change: each of the 5 agents reported before the departure (its first
    # and its settled status) and again after it (the live set changed)
    assert check_statuses(sw) >= 3 * 5
    assert not any((d.run_.state.z == 1).any() for d in sw.daemons.values())


@pytest.fixture(scope="module")
def settled():
    sw = TickedSwarm(generate("uniform", 3, 8, seed=2))
    sw.converge()
    return sw


def snapshot(d: AgentDaemon):
    r = d.run_
    return (
        id(r),
        r.mission.mission_id,
        r.state.y.tobytes(),
        r.state.z.tobytes(),
        r.state.s.tobytes(),
        r.state.bundle,
        r.state.path,
        r.state.steps,
        tuple(r.session.members.heard),
        tuple(r.session.members.token),
        len(r.heap),
        dict(r.session.last_delivered),
        tuple(d.mission_ids),
        frozenset(d.tokens),
        r.session.group,
        frozenset(r.session.departed),
        r.injector.config,
    )


_VALUES = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=40)
    | st.lists(st.integers(-3, 10), max_size=4)
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    kind=st.sampled_from(["bid", "mission", "assignment"]),
    how=st.sampled_from(["field", "bytes", "random"]),
    data=st.data(),
)
def test_fuzzed_payloads_through_dispatch_change_no_state(settled, kind, how, data):
    """Random bytes and mutated valid messages handed to the daemon's dispatch: whatever is not a
    valid message (for a bid: of its key's agent; for a mission: a new one) changes no state."""
    d, scn = settled.daemons["a0"], settled.scn
    a1 = settled.daemons["a1"]
    valid = {
        "bid": encode_bid(a1.run_.engine.message(a1.run_.state), "m1"),
        "mission": settled.payload,
        "assignment": encode_assignment("m1", {"assignment": {"a0": []}}),
    }[kind]
    if how == "field":
        obj = msgpack.unpackb(valid, raw=False)
        obj[data.draw(st.sampled_from(sorted(obj)))] = data.draw(_VALUES)
        payload = msgpack.packb(obj, use_bin_type=True)
    elif how == "bytes":
        buf = bytearray(valid)
        for pos in data.draw(st.lists(st.integers(0, len(buf) - 1), min_size=1, max_size=4)):
            buf[pos] ^= data.draw(st.integers(1, 255))
        payload = bytes(buf)
    else:
        payload = data.draw(st.binary(max_size=300))
    key = {"bid": KEYS.bid("a1"), "mission": KEYS.mission, "assignment": KEYS.assignment}[kind]
    try:
        if kind == "bid" and decode_bid(payload, mission="m1", n_agents=3, n_tasks=scn.n_tasks).sender == 1:
            return  # a valid bid of a1: the daemon must accept it
        if kind == "mission" and decode_mission(payload).mission_id != "m1":
            return  # a valid new mission (if its scenario is valid) replaces the current one
        if kind == "assignment":
            decode_assignment(payload, mission="m1")
            return
    except WireError:
        pass
    refused = ("invalid", "stale_mission", "foreign_mission")
    before, counted = snapshot(d), sum(d.counters[k] for k in refused)
    held_before = sum(len(keys) for _, keys in d.unknown.held.values())
    d.dispatch(kind, key, payload)
    # a well-formed message of an unknown mission is held, and counted foreign when its grace ends
    held = sum(len(keys) for _, keys in d.unknown.held.values()) - held_before
    assert snapshot(d) == before
    assert sum(d.counters[k] for k in refused) + held >= counted + (kind != "mission")


def test_stranger_mission_out_of_bounds_is_refused_and_counted():
    """A mission with period_ms=0.001 (or a stranger's settle/dead outside the bounds) is refused
    with a logged reason, counted as invalid_mission on the mission key, and the agents stay on
    their mission."""
    sw = TickedSwarm(generate("uniform", 3, 8, seed=2))
    sw.converge()
    stranger = sw.bus.open()
    for change in ({"period_ms": 0.001}, {"dead_ms": 1e12}, {"settle_ms": -5.0}):
        obj = {**msgpack.unpackb(encode_mission(sw.mission), raw=False), "mission": "evil-1", **change}
        stranger.put(KEYS.mission, msgpack.packb(obj, use_bin_type=True))
    sw.run(0.2)
    for d in sw.daemons.values():
        assert d.run_.mission.mission_id == "m1"
        assert d.counters["invalid_mission"] == 3 and d.counters["invalid_mission/mission"] == 3
    assert sw.agreed()
    stranger.close()


def test_flood_is_bounded_attributed_and_heartbeats_go_on():
    """Random 200-byte payloads and forged well-formed bids on bid/a1, 20 000 between two ticks,
    for 3 s: at most one stored bid per sender, every agent keeps beating (its heartbeat), the
    flood is attributed to bid/a1 (invalid_bid for the noise, rate_limited_bid for the well-formed
    bids beyond the cap), and after it the swarm agrees again."""
    sw = TickedSwarm(generate("uniform", 3, 9, seed=6))
    sw.converge()
    m = sw.scn.n_tasks
    evil = sw.bus.open()
    forged = encode_bid(
        BidMessage(1, np.full(m, 1e9), np.ones(m, dtype=np.int32), np.full(3, 2**40, dtype=np.int64), "H2"), "m1"
    )
    rng = np.random.default_rng(0)
    before = len(sw.beats)
    for _ in range(30):
        for i in range(20_000):
            evil.put(KEYS.bid("a1"), forged if i % 10 == 0 else rng.bytes(200))
        assert all(len(d.inbox.bids) <= 2 for d in sw.daemons.values())
        sw.run(0.1)
    per_agent = [sum(SwarmKeys.last_chunk(k) == a for _, k, _ in sw.beats[before:]) for a in sw.daemons]
    assert min(per_agent) >= 20  # one beat per 125 ms (a quarter of dead_ms) over 3 s, give or take
    c = sw.daemons["a0"].counters
    assert c["invalid_bid/a1"] > 400_000 and c["rate_limited_bid/a1"] > 40_000  # noise, then the forged bids
    evil.close()
    sw.run(1.0)
    sw.converge()


def test_late_bids_of_an_earlier_mission_are_stale_not_invalid():
    """After a new mission, a late bid of the previous one is counted as stale_mission, not invalid."""
    sw = TickedSwarm(generate("uniform", 3, 8, seed=2))
    sw.converge()
    old = next(p for _, k, p in reversed(sw.bids) if k.endswith("/a1"))
    sw.publish(sw.next_mission("m2"))
    sw.run(0.05)
    sw.orch.put(KEYS.bid("a1"), old)
    sw.run(0.05)
    c = sw.daemons["a0"].counters
    assert sw.daemons["a0"].run_.mission.mission_id == "m2"
    assert c["stale_mission"] == 1 and c["stale_mission/a1"] == 1 and c["invalid"] == 0
    sw.converge()


def test_stalled_agent_drops_its_claims_and_is_never_rewon_by_stale_bids():
    """a1 holds tasks; it is stalled (not ticked: its zenoh threads are frozen too, messages wait)
    for 2 s while the heartbeat timeout is 0.5 s. The others release it and re-auction its tasks.
    When it runs again it counts a stall, drops its claims at once, and bids afresh with newer
    stamps; a bid of its old life put on the network again is ignored by everyone; all agree."""
    sw = TickedSwarm(generate("uniform", 3, 9, seed=4))
    sw.converge()
    assert sw.state("a1").bundle
    old_claims = set(sw.state("a1").bundle)
    stale = next(p for _, k, p in reversed(sw.bids) if k.endswith("/a1"))
    n_stale = len(sw.bids)
    sw.run(2.0, skip=("a1",))
    for aid in ("a0", "a2"):
        assert sw.daemons[aid].counters["departures"] == 1 and 1 in sw.daemons[aid].run_.session.departed
        assert not (sw.state(aid).z == 1).any()
    assert sw.agreed(among=("a0", "a2"))
    t_resume = sw.clock.t
    sw.run(0.01)
    a1 = sw.daemons["a1"]
    assert a1.counters["stalls"] == 1 and a1.run_.state.path == () and not (a1.run_.state.z == 1).any()
    sw.converge()
    heard = Bases(3, 9)  # what a receiver that hears every bid of a1 makes of them (deltas applied)
    a1_bids = [(i, t, heard.read(p, mission="m1")) for i, (t, k, p) in enumerate(sw.bids)]
    a1_bids = [(i, t, b) for i, t, b in a1_bids if b is not None and b.sender == 1]
    stale_stamp = [b for i, _, b in a1_bids if i < n_stale][-1].s[1]
    fresh = [b for _, t, b in a1_bids if t > t_resume]
    assert fresh and all(b.s[1] > stale_stamp for b in fresh)
    before = {a: (sw.state(a).z.copy(), sw.state(a).stale_messages) for a in ("a0", "a2")}
    sw.orch.put(KEYS.bid("a1"), stale)
    sw.run(0.3)
    for a in ("a0", "a2"):
        np.testing.assert_array_equal(sw.state(a).z, before[a][0])
    assert sw.agreed() and a1.counters["stalls"] == 1
    held = [j for d in sw.daemons.values() for j in d.run_.state.path]
    assert len(held) == len(set(held))
    assert set(owners(sw.state("a0"))) >= old_claims  # a1's old tasks are all held by someone


def test_partition_then_heal_on_the_agents_own_clock():
    """fault.schedule: a partition {a0, a1} | {a2, a3} at 0.5 s; the groups stop hearing each other
    and release each other after the heartbeat timeout, each agreeing inside; a heal at 3 s
    brings one conflict-free agreement of all four."""
    scn = generate("uniform", 4, 10, seed=3)
    fault = {"schedule": [{"at_s": 0.5, "partition": [[0, 1], [2, 3]]}, {"at_s": 3.0, "heal": True}]}
    sw = TickedSwarm(scn, fault=fault)
    sw.run(2.9)
    for a, other in (("a0", {2, 3}), ("a3", {0, 1})):
        d = sw.daemons[a]
        assert d.run_.session.departed == other and d.counters["partitioned"] > 0
    assert sw.agreed(among=("a0", "a1")) and sw.agreed(among=("a2", "a3"))
    sw.run(0.2)
    sw.converge()
    assert all(not d.run_.session.departed and d.run_.session.group is None for d in sw.daemons.values())
    held = [j for d in sw.daemons.values() for j in d.run_.state.path]
    assert len(held) == len(set(held)) and check_statuses(sw) > 0


def test_clock_skew_and_network_changes_from_the_mission():
    """clock_skew_ms shifts an agent's engine stamps (its own clock domain only; the others take
    its stamps as they are); a scheduled drop change reaches the fault injector at its time."""
    scn = generate("uniform", 3, 8, seed=5)
    fault = {"clock_skew_ms": [0, -600_000, 0], "schedule": [{"at_s": 0.05, "drop": 0.5, "duplicate": 0.1}]}
    sw = TickedSwarm(scn, fault=fault)
    sw.run(0.04)
    assert all(d.run_.injector.config.drop == 0.0 for d in sw.daemons.values())
    sw.run(0.03)  # the mission arrived at the first tick
    assert all(d.run_.injector.config.drop == 0.5 for d in sw.daemons.values())
    sw.converge()
    assert sum(d.run_.injector.dropped for d in sw.daemons.values()) > 0
    now_ms = (EPOCH + sw.clock.t) * 1000
    a1_own, a0_own = sw.state("a1").s[1], sw.state("a0").s[0]
    assert abs(a1_own - (now_ms - 600_000)) < 5_000 and abs(a0_own - now_ms) < 5_000
    assert now_ms - 610_000 < sw.state("a0").s[1] <= a1_own  # a0 holds a1's stamps as a1 made them


def test_mission_with_a_bad_schedule_is_refused():
    """A schedule that cannot be applied refuses the mission (counted), the agents stay idle."""
    scn = generate("uniform", 2, 4, seed=1)
    sw = TickedSwarm(scn, fault={"schedule": [{"at_s": 1.0, "partition": [[0, 5]]}]})
    sw.run(0.1)
    assert all(d.run_ is None and d.counters["invalid_mission"] == 1 for d in sw.daemons.values())


def _gathering_run():
    """Agent 0's run of a 5 x 10 mission (period 200 ms: a gather waits 20 ms), every agent live."""
    from aicbba_daemon.daemon.mission import MissionRun

    scn = generate("uniform", 5, 10, seed=1)
    mission = Mission(
        mission_id="m1",
        scenario=scn.to_json(),
        algorithm="cbba",
        heuristic="H1",
        seed=0,
        fault={},
        settle_ms=100.0,
        period_ms=200.0,
        dead_ms=1000.0,
    )
    run = MissionRun(mission, scn, 0, "H1", {}, set(scn.agent_ids), now=0.0)
    run.session.members.sweep(0.0)
    return scn, run, run.session


def test_a_step_gathers_bids_from_half_the_live_neighbours_or_waits_a_tenth_of_a_period():
    """Gathering (docs/protocol.md): one due bid of 4 live neighbours waits 0.1 period; bids of 2
    are stepped on at once; a first step or a pending release never waits; nothing due is inf."""
    from collections import Counter

    scn, run, session = _gathering_run()
    assert session.neighbors & session.members.live == {1, 2, 3, 4}
    engines = [run.engine.__class__(scn.problem, k, "H1") for k in range(5)]
    bids = [e.message(e.step(e.initial_state(), [], 5)[0]) for e in engines]
    run.enqueue(bids[1], b"1", 1.0, Counter())
    assert run.gather_until(1.0) == 1.0  # the first step does not wait
    session.state = run.engine.step(session.state, [], 10)[0]
    session.dirty = False
    assert run.gather_until(0.5) == math.inf  # nothing due yet
    assert run.gather_until(1.0) == pytest.approx(1.02)
    assert run.next_deadline() <= 1.02 + 1e-9
    run.enqueue(bids[2], b"2", 1.01, Counter())
    assert run.gather_until(1.01) == 1.01
    session.dirty = True
    run.heap = run.heap[:1]
    assert run.gather_until(1.0) == 1.0


def test_due_bids_that_all_say_the_agents_own_state_are_not_gathered():
    """A due bid whose (y, z) is the agent's own is skipped by the step (``agreeing``): it does not
    wait for others, so agreement is heard at once; one that differs still waits; with
    ``skip_agreeing`` off (the step reads it) it waits too."""
    from collections import Counter
    from dataclasses import replace

    from aicbba_daemon.core.cbba import digest

    scn, run, session = _gathering_run()
    session.state, session.dirty = run.engine.step(session.state, [], 10)[0], False
    other = run.engine.__class__(scn.problem, 2, "H1")
    differs = other.message(other.step(other.initial_state(), [], 5)[0])
    assert digest(differs) != session.own_digest()
    run.enqueue(differs, b"2", 1.0, Counter())
    assert run.gather_until(1.0) == pytest.approx(1.02)  # one bid of 4 neighbours, news: gathered
    run.heap = []
    same = replace(run.engine.message(session.state), sender=1)
    assert digest(same) == session.own_digest()
    run.enqueue(same, b"1", 1.0, Counter())
    assert run.gather_until(1.0) == 1.0  # agreeing: at once
    session.rules = replace(session.rules, skip_agreeing=False)
    assert run.gather_until(1.0) == pytest.approx(1.02)  # the step would read it: gathered
