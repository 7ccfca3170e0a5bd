"""The orchestrator's monitor on an in-memory bus: what it refuses, counts and concludes.

A tiny hand-checkable world: 3 agents, 4 tasks on a line, unlimited energy except where a test
says otherwise. Statuses are built here from chosen winners, so each test knows the truth.
"""

from __future__ import annotations

import numpy as np

from aicbba_daemon.core.cbba import digest
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.daemon.monitor import SwarmMonitor
from aicbba_daemon.daemon.report import derive_paths, verdict_of
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, Status, encode_status

KEYS = SwarmKeys("mon")
SCN = scenario_from_dict(
    {
        "version": 1,
        "name": "mon",
        "agents": [{"id": f"a{i}", "start": [0, 0], "energy": 80.0 if i == 2 else None} for i in range(3)],
        "tasks": [{"id": f"t{j}", "position": [10 * (j + 1), 0], "reward": 50.0} for j in range(4)],
    }
)
Z = np.array([0, 0, 1, 1], dtype=np.int32)  # a0: t0 t1, a1: t2 t3, a2: nothing
Y = np.array([40.0, 30.0, 20.0, 10.0])


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def status(i: int, *, mission="m1", z=Z, y=Y, path=None, settled=True, live=(0, 1, 2), rounds=5, key_id=None):
    path = tuple(int(j) for j in np.flatnonzero(z == i)) if path is None else tuple(path)
    st = Status(
        mission_id=mission,
        agent=key_id or f"a{i}",
        index=i,
        digest=digest(_State(z, y)),
        rounds=rounds,
        settled=settled,
        heuristic="H1",
        path=path,
        counters={},
        quiet_ms=10,
        live=tuple(live),
        y=y,
        z=z,
    )
    return encode_status(st)


class _State:
    def __init__(self, z, y):
        self.z, self.y = z, y


def world(dead_ms=1000.0):
    bus, clock = MemoryBus(), Clock()
    orch = bus.open()
    mon = SwarmMonitor(orch, KEYS, SCN.agent_ids, clock=clock)
    agents = [bus.open() for _ in range(3)]
    for i, t in enumerate(agents):
        t.declare_token(KEYS.alive(f"a{i}"))
    mon.begin(SCN, Mission(mission_id="m1", scenario=SCN.to_json(), dead_ms=dead_ms, period_ms=100.0))
    return mon, agents, clock


def test_agreement_gives_the_agents_own_paths_and_an_ok_verdict():
    mon, agents, _ = world()
    for i, t in enumerate(agents):
        t.put(KEYS.status(f"a{i}"), status(i))
    snap = mon.snapshot()
    assert snap.converged and snap.groups == [[0, 1, 2]]
    paths = derive_paths(SCN, mon, snap)
    assert paths == [[0, 1], [2, 3], []]
    assert verdict_of(SCN, mon, snap, paths, 0, timed_out=False)["ok"]


def test_a_path_contradicting_its_own_winners_is_refused_and_counted():
    """The forged-status attack: a1 'holds every task' with the agreed (y, z): refused."""
    mon, agents, _ = world()
    agents[1].put(KEYS.status("a1"), status(1, path=(0, 1, 2, 3)))
    assert mon.suspicious["rejected_path:a1"] == 1 and 1 not in mon.statuses


def test_an_infeasible_order_is_refused():
    """a2 (80 energy, from x=0, open path) may hold all four tasks in order (40) but not zig-zag
    t3, t0, t2, t1 (40 + 30 + 20 + 10 = 100): the same winners, a forged order, refused."""
    mon, agents, _ = world()
    z = np.array([2, 2, 2, 2], dtype=np.int32)
    agents[2].put(KEYS.status("a2"), status(2, z=z, path=(0, 1, 2, 3)))
    assert 2 in mon.statuses and mon.suspicious["rejected_path:a2"] == 0
    agents[2].put(KEYS.status("a2"), status(2, z=z, path=(3, 0, 2, 1)))
    assert mon.suspicious["rejected_path:a2"] == 1 and mon.statuses[2][0].path == (0, 1, 2, 3)


def test_a_status_on_another_agents_key_is_a_forged_sender():
    mon, agents, _ = world()
    agents[0].put(KEYS.status("a1"), status(0))
    assert mon.suspicious["forged_sender:a1"] == 1 and not mon.statuses


def test_strangers_keys_share_one_counter_and_floods_are_rate_capped():
    mon, agents, clock = world()
    for n in range(50):
        agents[0].put(KEYS.status(f"x{n}"), b"junk")
    assert mon.suspicious["foreign_sender:?"] == 50 and len(mon.buckets) == 0
    for _ in range(1000):
        agents[0].put(KEYS.status("a0"), status(0))
    assert mon.suspicious["rate_limited_status:a0"] >= 1000 - 100
    clock.t += 1.0
    agents[0].put(KEYS.status("a0"), status(0))
    assert mon.statuses[0][1] == clock.t  # the cap refills


def test_statuses_of_other_missions_are_stale_or_moved_on_never_suspicious():
    """Before an agent reports our mission, a status of another is its previous mission's (stale,
    also when another orchestrator ran it); after, the agent moved on (counted apart)."""
    mon, agents, _ = world()
    mon.begin(SCN, Mission(mission_id="m2", scenario=SCN.to_json(), dead_ms=1000.0, period_ms=100.0))
    agents[0].put(KEYS.status("a0"), status(0, mission="m1"))
    agents[0].put(KEYS.status("a0"), status(0, mission="zz"))
    assert mon.suspicious["stale_mission:a0"] == 2 and "foreign_mission:a0" not in mon.suspicious
    agents[0].put(KEYS.status("a0"), status(0, mission="m2"))
    agents[0].put(KEYS.status("a0"), status(0, mission="zz"))
    assert mon.moved_on["zz"] == 1 and mon.suspicious["stale_mission:a0"] == 2


def test_a_mission_every_agent_left_for_another_is_superseded():
    mon, agents, clock = world(dead_ms=1000.0)
    mon.begin(SCN, Mission(mission_id="m2", scenario=SCN.to_json(), dead_ms=1000.0, period_ms=100.0))
    for i, t in enumerate(agents):
        t.put(KEYS.status(f"a{i}"), status(i, mission="m2"))
    clock.t += 0.5
    for i, t in enumerate(agents[:2]):
        t.put(KEYS.status(f"a{i}"), status(i, mission="mx"))
    assert mon.snapshot().superseded_by is None  # a2 still runs ours
    agents[2].put(KEYS.status("a2"), status(2, mission="mx"))
    assert mon.snapshot().superseded_by is None  # not a heartbeat timeout since we published yet
    clock.t += 0.6
    for i, t in enumerate(agents):
        t.put(KEYS.status(f"a{i}"), status(i, mission="mx"))
    assert mon.snapshot().superseded_by == "mx"


def test_silent_and_departed_are_told_apart():
    """a1 keeps its token but stops reporting (silent); a2's token vanishes (departed)."""
    mon, agents, clock = world(dead_ms=1000.0)
    for i, t in enumerate(agents):
        t.put(KEYS.status(f"a{i}"), status(i))
    agents[2].close()
    clock.t += 2.0
    agents[0].put(KEYS.status("a0"), status(0, live=(0,)))
    snap = mon.snapshot()
    assert snap.live == {0} and snap.silent == {1} and snap.departed == {2}
    paths = derive_paths(SCN, mon, snap)
    v = verdict_of(SCN, mon, snap, paths, 0, timed_out=False)
    assert v["silent"] == ["a1"] and v["departed"] == ["a2"] and v["exit_code"] == 3


def test_groups_that_do_not_hear_each_other_are_components():
    """a0 hears only itself, a1 and a2 only each other: two components, each agreed, not one."""
    mon, agents, _ = world()
    z0 = np.array([0, 0, 0, 0], dtype=np.int32)
    agents[0].put(KEYS.status("a0"), status(0, z=z0, live=(0,)))
    for i in (1, 2):
        agents[i].put(KEYS.status(f"a{i}"), status(i, live=(1, 2)))
    snap = mon.snapshot()
    assert snap.groups == [[0], [1, 2]] and snap.agreed and not snap.converged
    paths = derive_paths(SCN, mon, snap)
    v = verdict_of(SCN, mon, snap, paths, 0, timed_out=False)
    assert v["exit_code"] == 3 and any("partitioned" in r for r in v["reasons"])


def test_disagreeing_or_unsettled_is_not_agreed():
    mon, agents, _ = world()
    agents[0].put(KEYS.status("a0"), status(0))
    agents[1].put(KEYS.status("a1"), status(1, settled=False))
    agents[2].put(KEYS.status("a2"), status(2))
    assert not mon.snapshot().agreed
    agents[1].put(KEYS.status("a1"), status(1, z=np.array([1, 1, 1, 1], dtype=np.int32)))
    snap = mon.snapshot()
    assert not snap.agreed and snap.digests == 2


def test_a_survivor_that_still_hears_a_departed_agent_has_not_agreed():
    mon, agents, _ = world()
    agents[2].close()
    agents[0].put(KEYS.status("a0"), status(0, live=(0, 1)))
    agents[1].put(KEYS.status("a1"), status(1, live=(0, 1, 2)))  # not yet released a2
    assert not mon.snapshot().agreed
    agents[1].put(KEYS.status("a1"), status(1, live=(0, 1)))
    assert mon.snapshot().converged


def test_a_result_keeps_the_statuses_its_verdict_was_judged_on_when_a_fresh_one_is_unsettled():
    """After convergence the orchestrator asks for fresh statuses (current counters); one that is
    momentarily unsettled (a beat that overtook a bid) must not replace the settled ones the
    verdict was judged on, or the published result contradicts its own verdict."""
    from types import SimpleNamespace

    from aicbba_daemon.daemon.monitor import Snapshot
    from aicbba_daemon.daemon.orchestrator import Swarm

    judged = Snapshot(live={0, 1}, reported=2, settled=2, digests=1, converged=True, state_key=("d",))
    fresh = Snapshot(live={0, 1}, reported=2, settled=1, digests=1, converged=False, state_key=("d",))
    later = Snapshot(live={0, 1}, reported=2, settled=2, digests=1, converged=True, state_key=("d",))
    mission = SimpleNamespace(period_ms=100.0)
    for now, expected in ((fresh, judged), (later, later)):
        monitor = SimpleNamespace(refresh=lambda timeout_s: True, snapshot=lambda now=now: now)
        assert Swarm._fresh(SimpleNamespace(monitor=monitor), judged, mission) is expected
