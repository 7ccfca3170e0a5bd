"""The improvement phase in the agent daemons (docs/protocol.md, "The improvement phase"): daemons
on the in-memory bus with a fake clock, watched by the orchestrator's monitor, agree, run the
phase over ``phase/<id>`` and end on the same improved paths, which the monitor's verdict holds;
lost phase messages (the mission's drop) are re-sent; ``improve`` off keeps CBBA's allocation."""

from __future__ import annotations

import numpy as np
import pytest

from aicbba_daemon.algorithms.improve import improve_paths
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.scoring import evaluate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig, SwarmOptions
from aicbba_daemon.daemon.monitor import SwarmMonitor
from aicbba_daemon.daemon.phasing import static_reason
from aicbba_daemon.daemon.report import derive_paths, improve_metrics, verdict_of
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.phases import decode_phase, encode_phase
from aicbba_daemon.transport.plans import decode_plan
from aicbba_daemon.transport.wire import Mission, WireError, decode_mission, decode_status, encode_mission

KEYS = SwarmKeys("phase")


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def _swarm(n: int, m: int, seed: int, *, improve: bool = True, drop: float = 0.0, family: str = "uniform"):
    scn = generate(family, n, m, seed=seed)
    bus, clock = MemoryBus(), Clock()
    daemons = [
        AgentDaemon(AgentConfig(id=aid, swarm=KEYS.swarm), bus.open(), clock=clock, wall=lambda: clock.t)
        for aid in scn.agent_ids
    ]
    orch = bus.open()
    monitor = SwarmMonitor(orch, KEYS, scn.agent_ids, clock=clock)
    for d in daemons:
        d.start()
    mission = Mission(
        mission_id="m1",
        scenario=scn.to_json(),
        heuristic="H2",
        settle_ms=200.0,
        dead_ms=3000.0,
        improve=improve,
        fault={"drop": drop, "seed": seed},
    )
    monitor.begin(scn, mission)
    settled: list[str] = []  # the digest of every status that says settled
    orch.subscribe(KEYS.status(), lambda key, p: settled.extend([st.digest] if (st := _status(p, scn)).settled else []))
    agreed: list[str] = []  # the digest of every plan that says agreed
    orch.subscribe(KEYS.plan(), lambda key, p: agreed.extend([pl.digest] if (pl := _plan(key, p)).agreed else []))
    orch.put(KEYS.mission, encode_mission(mission))
    monitor.settled_digests, monitor.agreed_plans = settled, agreed  # type: ignore[attr-defined]
    return scn, clock, daemons, monitor


def _plan(key: str, payload: bytes):
    return decode_plan(payload, agent=SwarmKeys.last_chunk(key))


def _status(payload: bytes, scn):
    return decode_status(payload, mission="m1", n_agents=scn.n_agents, n_tasks=scn.n_tasks)


def _agree(clock: Clock, daemons: list[AgentDaemon], monitor: SwarmMonitor, seconds: float = 30.0):
    """Tick until the monitor sees the swarm converged (every status settled on one digest)."""
    end = clock.t + seconds
    while clock.t < end:
        for d in daemons:
            d.tick(0)
        clock.t += 0.01
        snap = monitor.snapshot()
        if snap.converged:
            return snap
    raise AssertionError("no agreement within the fake time")


def _plain(n: int, m: int, seed: int, family: str = "uniform") -> list[list[int]]:
    scn, clock, daemons, monitor = _swarm(n, m, seed, improve=False, family=family)
    snap = _agree(clock, daemons, monitor)
    assert all(d.phaser is not None and d.phaser.started == 0 for d in daemons)
    return derive_paths(scn, monitor, snap)


@pytest.mark.parametrize(("n", "m", "seed", "drop"), [(4, 16, 2, 0.0), (5, 25, 7, 0.3)])
def test_the_swarm_agrees_on_the_improved_paths(n, m, seed, drop):
    """Every agent ends on the paths the in-process rounds make from the agreed paths; the
    monitor's verdict holds on them (converged, conflict-free, feasible); the score is at least
    plain CBBA's; with 30 % of the messages dropped no round times out (bids are re-sent)."""
    scn, clock, daemons, monitor = _swarm(n, m, seed, drop=drop)
    snap = _agree(clock, daemons, monitor)
    paths = derive_paths(scn, monitor, snap)
    assert all(list(d.run_.state.path) == paths[i] for i, d in enumerate(daemons))
    start = daemons[0].phaser.phase.start_paths
    ref = improve_paths(scn.problem, start, incremental=False)
    assert paths == ref.paths
    verdict = verdict_of(scn, monitor, snap, paths, 0, timed_out=False)
    assert verdict["ok"] and verdict["exit_code"] == 0
    ev = evaluate(scn.problem, paths)
    assert ev.conflicts == 0 and ev.feasible
    assert ev.score >= evaluate(scn.problem, _plain(n, m, seed)).score - 1e-9
    assert ev.score > ref.score_before  # these scenarios leave CBBA room to improve
    opts = SwarmOptions(improve=True)
    metrics = improve_metrics(scn, opts, monitor, snap, paths)
    assert metrics["score_after"] == pytest.approx(ev.score)
    assert metrics["score_before"] == pytest.approx(ref.score_before, abs=1e-5)
    assert metrics["rounds"] == ref.rounds
    assert sum(metrics["moves"].values()) > 0 and metrics["messages_sent"] >= n * ref.rounds
    assert metrics["timeouts"] == 0
    final = snap.state_key[0][1]
    assert set(monitor.settled_digests) == {final}  # the state before the phase was never reported settled
    assert set(monitor.agreed_plans) == {final}  # nor told a robot as agreed
    dropped = sum(d.phaser.injector.dropped for d in daemons)
    assert (dropped > 0) == (drop > 0)


def test_without_improve_the_swarm_keeps_plain_cbba():
    scn, clock, daemons, monitor = _swarm(4, 16, 2, improve=False)
    snap = _agree(clock, daemons, monitor)
    assert all(d.phaser.started == 0 and not d.phaser.figures for d in daemons)
    paths = derive_paths(scn, monitor, snap)
    assert improve_metrics(scn, SwarmOptions(improve=False), monitor, snap, paths) is None
    improved = improve_paths(scn.problem, paths)
    assert improved.score_after > evaluate(scn.problem, paths).score  # the phase would have changed it


def test_a_departure_during_the_phase_leaves_the_survivors_agreed():
    """An agent that goes silent mid-phase: the survivors' round times out or its release ends
    the phase; they go on (CBBA, then a new phase among themselves) and agree without it."""
    scn, clock, daemons, monitor = _swarm(4, 16, 2)
    end = clock.t + 20
    while clock.t < end and not any(d.phaser is not None and d.phaser.phase is not None for d in daemons):
        for d in daemons:
            d.tick(0)
        clock.t += 0.01
    assert not all(d.phaser.phase is not None and d.phaser.phase.done for d in daemons)
    survivors = daemons[:3]
    daemons[3].transport.close()  # its token goes: the others release it
    snap = _agree(clock, survivors, monitor)
    paths = derive_paths(scn, monitor, snap)
    assert paths[3] == [] and all(list(d.run_.state.path) == paths[i] for i, d in enumerate(survivors))
    verdict = verdict_of(scn, monitor, snap, paths, 0, timed_out=False)
    assert verdict["ok"] and evaluate(scn.problem, paths).conflicts == 0
    assert sum(d.phaser.figures["phase_aborted"] for d in survivors) >= 1  # a phase had begun with a3
    assert all(d.phaser.phase.live == (0, 1, 2) for d in survivors)  # the second phase, among the survivors


def test_the_mission_carries_improve_and_live_missions_run_no_phase():
    mission = Mission(mission_id="m", scenario={"agents": [{}, {}]}, improve=True)
    assert decode_mission(encode_mission(mission)).improve
    assert not decode_mission(encode_mission(Mission(mission_id="m", scenario={}))).improve
    assert static_reason(mission) is None
    assert "live" in static_reason(Mission(mission_id="m", scenario={}, parent="p"))
    ring = {"neighbors": [[1], [0, 2], [1]]}
    assert "topology" in static_reason(Mission(mission_id="m", scenario={"agents": [{}, {}, {}]}, fault=ring))


def _msg(**kw):
    base = {"key": "k", "agent": 1, "round": 2, "final": None, "path": [0, 3], "bids": []}
    return {**base, **kw}


def test_phase_messages_round_trip_and_bad_ones_are_refused():
    bid = {"round": 2, "agent": 1, "bid": {"kind": "swap", "gain": 1.5, "tasks": [3], "changes": [[1, [3]], [0, [0]]]}}
    msg = _msg(bids=[bid, {"round": 1, "agent": 1, "bid": None}])
    assert decode_phase(encode_phase("m1", msg), mission="m1", n_agents=2, n_tasks=4) == msg
    for bad, field in [
        (_msg(agent=2), "agent"),
        (_msg(path=[4]), "path"),
        (_msg(final=3), "final"),
        (_msg(bids=[{**bid, "agent": 0}]), "bids.agent"),
        (_msg(bids=[{**bid, "bid": {**bid["bid"], "changes": [[5, []]]}}]), "bids.bid.changes"),
        (_msg(bids=[{**bid, "bid": {**bid["bid"], "gain": float("nan")}}]), "bids.bid.gain"),
        (_msg(bids=[bid, bid, bid]), "bids"),
    ]:
        with pytest.raises(WireError, match=f"^{field}:"):
            decode_phase(encode_phase("m1", bad), mission="m1", n_agents=2, n_tasks=4)


def test_a_forged_phase_message_counts_invalid_and_changes_nothing():
    scn, clock, daemons, monitor = _swarm(3, 9, 2)
    d = daemons[0]
    for _ in range(5):
        d.tick(0)
    d.dispatch("phase", KEYS.phase("a1"), encode_phase("m1", _msg(agent=2, path=[])))  # a2's index on a1's key
    d.dispatch("phase", KEYS.phase("a1"), b"\x00junk")
    assert d.inbox.counters()["invalid_phase/a1"] == 2
    assert d.phaser.heap == [] and not d.phaser.figures  # nothing queued for the phase


def test_a_restarted_agent_after_the_phase_is_agreed_with_again():
    """After the phase, a3's daemon restarts afresh: the others' engines unfreeze (their live set
    changed), CBBA takes a3 back in, and the swarm agrees on a conflict-free state again."""
    scn, clock, daemons, monitor = _swarm(4, 16, 2)
    _agree(clock, daemons, monitor)
    daemons[3].transport.close()
    _agree(clock, daemons[:3], monitor)
    bus = daemons[0].transport.bus
    daemons[3] = AgentDaemon(AgentConfig(id="a3", swarm=KEYS.swarm), bus.open(), clock=clock, wall=lambda: clock.t)
    daemons[3].start()
    snap = _agree(clock, daemons, monitor)
    paths = derive_paths(scn, monitor, snap)
    assert snap.live == {0, 1, 2, 3} and verdict_of(scn, monitor, snap, paths, 0, timed_out=False)["ok"]
    assert evaluate(scn.problem, paths).conflicts == 0
    assert all(list(d.run_.state.path) == paths[i] for i, d in enumerate(daemons))


def test_the_phase_state_is_the_same_winners_and_bids_on_every_agent():
    """Every agent's CBBA state from the same final paths: one (y, z), so one digest; each
    agent's own path its bundle, exactly the tasks z gives it; every held task's bid positive."""
    from aicbba_daemon.core.cbba import CbbaEngine, digest
    from aicbba_daemon.daemon.phasing import phase_state

    scn = generate("uniform", 3, 12, seed=1)
    p = scn.problem
    paths = improve_paths(p, [[], [], []]).paths
    states = [phase_state(p, CbbaEngine(p, i, "H2").initial_state(), paths, 5) for i in range(3)]
    assert len({digest(st) for st in states}) == 1
    for i, st in enumerate(states):
        assert list(st.path) == paths[i] == list(st.bundle)
        assert sorted(st.path) == sorted(int(j) for j in (st.z == i).nonzero()[0])
        assert all(st.y[j] > 0 for j in st.path) and st.s[i] == 5 and not st.needs_build
    held = {j for path in paths for j in path}
    assert all(states[0].y[j] == 0 and states[0].z[j] == -1 for j in range(p.n_tasks) if j not in held)


def test_agents_that_ended_apart_unfreeze_and_agree_again():
    """One agent holds another phase result than the others (as when its final round was not
    heard): each frozen engine sees a live neighbour say another digest for longer than
    ``dead_ms``, unfreezes, and CBBA (then a new phase) brings them to one state again."""
    from aicbba_daemon.daemon.phasing import phase_state

    scn, clock, daemons, monitor = _swarm(4, 16, 2)
    snap = _agree(clock, daemons, monitor)
    paths = derive_paths(scn, monitor, snap)
    k = next(i for i, p in enumerate(paths) if p)
    apart = [list(p) for p in paths]
    apart[k] = apart[k][1:]  # one task fewer: another (worse) result, feasible
    d = daemons[0]
    s = d.run_.session
    s.adopt(phase_state(scn.problem, s.state, apart, int(clock.t * 1000) + 1), clock.t)
    d.phaser.frozen, d.phaser.phase = s.own_digest(), None
    assert d.phaser.holds()
    snap = _agree(clock, daemons, monitor, seconds=40)
    again = derive_paths(scn, monitor, snap)
    assert all(list(x.run_.state.path) == again[i] for i, x in enumerate(daemons))
    assert evaluate(scn.problem, again).conflicts == 0 and verdict_of(scn, monitor, snap, again, 0, False)["ok"]
    assert sum(x.phaser.figures["phase_apart"] for x in daemons) >= 1


def test_an_agreed_swarm_wakes_to_start_its_phase():
    """The clock jumps from deadline to deadline (what each daemon's tick would sleep until): every
    agent starts its phase ``START_QUIET`` of the settle time after its view went quiet, because
    the phase's start is one of its deadlines, not at whatever wakes it next (here the view's
    settlement, a whole settle time after it went quiet)."""
    from aicbba_daemon.daemon.phasing import START_QUIET

    scn, clock, daemons, monitor = _swarm(4, 16, 2)
    waited: dict[int, float] = {}  # agent -> how long its view had been quiet when its phase started
    for _ in range(20_000):  # bounded: a deadline that is due but never consumed cannot spin forever
        if len(waited) == len(daemons) or clock.t > 20.0:
            break
        for i, d in enumerate(daemons):
            quiet = d.run_.session.quiet_since() if d.run_ is not None else None
            d.tick(0)
            if i not in waited and d.phaser is not None and d.phaser.started:
                waited[i] = clock.t - quiet
        if not any(d.inbox.ready.is_set() for d in daemons):  # nothing delivered: sleep to the next deadline
            due = [min(d.run_.next_deadline(), d.phaser.next_deadline()) for d in daemons if d.run_ is not None]
            clock.t = max(clock.t, min(due, default=clock.t + 0.01))
    settle_s = daemons[0].run_.session.timing.settle_s
    assert len(waited) == len(daemons)
    assert all(w == pytest.approx(START_QUIET * settle_s, abs=1e-6) for w in waited.values()), waited


def test_a_senders_agreed_path_is_checked_once_and_a_different_one_again(monkeypatch):
    """Every resend of a phase message carries the sender's agreed path: the receiver checks it
    against the agreed winners once; a different path from the same sender is checked (and a
    wrong one refused) all the same."""
    import aicbba_daemon.daemon.phasing as phasing

    scn, clock, daemons, monitor = _swarm(4, 16, 2)
    d = daemons[0]
    while (d.phaser is None or d.phaser.phase is None) and clock.t < 40.0:
        for x in daemons:
            x.tick(0)
        clock.t += 0.01
    assert d.phaser is not None and d.phaser.phase is not None, "no phase started within the fake time"
    held = d.phaser.origin.z
    k = next(a for a in range(1, 4) if (held == a).any())
    path = [int(j) for j in np.flatnonzero(held == k)]  # its tasks, in an order the check accepts
    calls = []
    monkeypatch.setattr(phasing, "path_problems", lambda p, a, q: calls.append(a) or [])
    d.phaser.paths_ok.clear()
    assert all(d.phaser._path_ok({"agent": k, "path": list(path)}) for _ in range(5))
    assert calls == [k]  # checked once
    wrong = path[:-1] + [int(np.flatnonzero(held != k)[0])]  # one task it does not hold
    refused = d.phaser.figures["phase_refused"]
    assert not d.phaser._path_ok({"agent": k, "path": wrong})
    assert d.phaser.figures["phase_refused"] == refused + 1
    assert d.phaser._path_ok({"agent": k, "path": path[::-1]}) and calls == [k, k]  # another order: checked
