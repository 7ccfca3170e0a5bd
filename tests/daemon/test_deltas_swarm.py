"""Deltas between daemons (transport/deltas.py, docs/protocol.md "bid"), on the memory bus and a
fake clock: every bid a receiver hands on is exactly what its sender sent, under drops too; a
delta whose base was lost is not applied, and the full state it asks for repairs it."""

from __future__ import annotations

import numpy as np
from test_agent_hardening import TickedSwarm

from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon import agent as agent_mod
from aicbba_daemon.daemon.mission import MissionRun
from aicbba_daemon.transport.deltas import is_delta


def same(a: BidMessage, b: BidMessage) -> bool:
    return (
        a.sender == b.sender
        and a.heuristic == b.heuristic
        and a.y.tobytes() == np.asarray(b.y, dtype=np.float64).tobytes()
        and np.array_equal(a.z, b.z)
        and np.array_equal(a.s, b.s)
    )


def recorded(monkeypatch) -> tuple[dict[bytes, BidMessage], list[int]]:
    """Record what every daemon encodes (payload -> message), and check every bid a receiver puts
    in its delivery heap against it; the list counts the checked bids."""
    sent: dict[bytes, BidMessage] = {}
    checked: list[int] = []
    real_next, real_enqueue = agent_mod.encode_next, MissionRun.enqueue

    def encode_next(outbox, msg, mission, now):
        data = real_next(outbox, msg, mission, now)
        sent[data] = msg
        return data

    def enqueue(self, msg, payload, now, counters, base=None):
        assert same(msg, sent[payload]), "a receiver's view of a bid differs from what was sent"
        checked.append(1)
        return real_enqueue(self, msg, payload, now, counters, base)

    monkeypatch.setattr(agent_mod, "encode_next", encode_next)
    monkeypatch.setattr(MissionRun, "enqueue", enqueue)
    return sent, checked


def test_under_drops_every_delivered_bid_is_the_one_sent(monkeypatch):
    """30 % drop, latency, jitter and duplicates on the receive side: every bid rebuilt from a
    delta equals the sender's message; deltas whose full state was dropped are counted unbased,
    asked for and repaired, and the swarm agrees."""
    sent, checked = recorded(monkeypatch)
    fault = {"drop": 0.3, "latency_ms": 20.0, "jitter_ms": 10.0, "duplicate": 0.2, "seed": 5}
    sw = TickedSwarm(generate("uniform", 5, 20, seed=2), fault=fault)
    sw.converge(timeout=30)
    c = [d.run_.status_counters(d.counters) for d in sw.daemons.values()]
    assert sum(x.get("deltas_sent", 0) for x in c) > 0 and sum(x.get("deltas_received", 0) for x in c) > 0
    assert sum(x.get("unbased", 0) for x in c) > 0 and sum(x.get("fulls_asked", 0) for x in c) > 0
    assert len(checked) > 50 and sum(x.get("dropped", 0) for x in c) > 0
    assert any(is_delta(p) for p in sent)


def test_a_lost_full_state_is_asked_for_and_repaired(monkeypatch):
    """a0 loses a1's next full state (dropped before it became a1's base at a0); a1's delta on it
    is refused as unbased, a0's beat asks a1 for a full state at once, a1 sends one, and a0 then
    holds a1's base and applies its deltas again."""
    recorded(monkeypatch)
    sw = TickedSwarm(generate("uniform", 3, 9, seed=4))
    sw.converge()
    a0, a1 = sw.daemons["a0"], sw.daemons["a1"]
    run0, lost = a0.run_, []
    real = run0.enqueue

    def lossy(msg, payload, now, counters, base=None):
        if base is not None and msg.sender == 1 and not lost:
            lost.append(payload)  # the network lost it
            return
        real(msg, payload, now, counters, base)

    run0.enqueue = lossy
    a1.run_.session.dirty = True  # a step: a newer stamp of its own, so the full state is a new one
    a1.run_.outbox.request()
    a1.run_.session.resend(sw.clock.t)
    sw.run(0.05)
    assert lost and a1.run_.outbox.fulls >= 2
    assert run0.bases.held[1].id != a1.run_.outbox.base.id
    before = a0.counters["unbased"], a0.counters["deltas_received"]
    a1.run_.session.resend(sw.clock.t)  # its next bid: a delta on the full a0 lost
    sw.run(0.02)
    assert a0.counters["unbased"] == before[0] + 1 and 1 in run0.want
    sw.run(0.5)
    assert a1.counters["fulls_asked"] >= 1 and not run0.want
    assert run0.bases.held[1].id == a1.run_.outbox.base.id
    a1.run_.session.resend(sw.clock.t)
    sw.run(0.05)
    assert a0.counters["deltas_received"] > before[1] and a0.counters["unbased"] == before[0] + 1
    sw.converge()
