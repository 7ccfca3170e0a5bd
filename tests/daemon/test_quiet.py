"""Quiet on the air (docs/protocol.md, lifecycle steps 5-6), daemons on the memory bus on a fake
clock: an agreed swarm puts only beats; a status goes out on change or when asked; the monitor
asks for a status that a beat names and it did not receive."""

from __future__ import annotations

from collections import Counter

from test_agent_hardening import KEYS, TickedSwarm

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.monitor import SwarmMonitor
from aicbba_daemon.transport.beats import decode_ask, encode_ask
from aicbba_daemon.transport.keys import SwarmKeys


def _per_agent(puts, since: int) -> Counter:
    return Counter(SwarmKeys.last_chunk(k) for k in (p[-2] for p in puts[since:]))


def test_an_agreed_swarm_puts_only_beats_four_per_timeout():
    sw = TickedSwarm(generate("uniform", 4, 12, seed=3))
    sw.converge()
    sw.run(0.5)  # settled statuses go out
    bids, statuses, beats = len(sw.bids), len(sw.statuses), len(sw.beats)
    sw.run(3.0)
    assert len(sw.bids) == bids and len(sw.statuses) == statuses  # nothing but beats
    per = _per_agent(sw.beats, beats)
    beat_s = sw.mission.dead_ms / 1000 / 4
    assert set(per) == set(sw.scn.agent_ids)
    assert all(abs(n - 3.0 / beat_s) <= 1 for n in per.values()), per


def test_an_ask_gets_each_asked_agent_s_status_once():
    sw = TickedSwarm(generate("uniform", 4, 12, seed=3))
    sw.converge()
    sw.run(0.5)
    before = len(sw.statuses)
    sw.orch.put(KEYS.ask, encode_ask(sw.mission.mission_id, (1, 3)))
    sw.run(0.2)
    assert sorted(SwarmKeys.last_chunk(k) for k, _ in sw.statuses[before:]) == ["a1", "a3"]
    before = len(sw.statuses)
    sw.orch.put(KEYS.ask, encode_ask(sw.mission.mission_id))  # empty: every agent
    sw.run(0.2)
    assert sorted(SwarmKeys.last_chunk(k) for k, _ in sw.statuses[before:]) == ["a0", "a1", "a2", "a3"]


def test_the_monitor_asks_for_a_status_it_missed():
    """A monitor that joined late (it missed the statuses) learns from the beats' revisions which
    statuses it lacks, asks for them, and then holds every agent's current status."""
    sw = TickedSwarm(generate("uniform", 4, 12, seed=3))
    sw.converge()
    sw.run(0.5)
    late = sw.bus.open()
    asks: list[tuple[int, ...]] = []
    sw.orch.subscribe(KEYS.ask, lambda k, p: asks.append(decode_ask(p, mission=sw.mission.mission_id, n_agents=4)))
    monitor = SwarmMonitor(late, KEYS, sw.scn.agent_ids, clock=sw.clock)
    monitor.begin(sw.scn, sw.mission)
    sw.run(0.3)  # beats arrive, naming revisions the monitor never received
    assert monitor.to_ask == {0, 1, 2, 3}
    monitor.snapshot()  # asks
    assert asks == [(0, 1, 2, 3)]
    sw.run(0.2)
    snap = monitor.snapshot()
    assert set(snap.statuses) == {0, 1, 2, 3} and snap.converged
