"""Issue 17 on daemons over the in-memory bus (ticked on a fake clock): the stamp bound, one
daemon per id, and the counters that used to warn on honest traffic."""

from __future__ import annotations

import numpy as np
import pytest
from test_agent_hardening import EPOCH, KEYS, TickedSwarm  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.stamps import MAX_STAMP
from aicbba_daemon.daemon.agent import AgentDaemon, DuplicateId
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.transport.wire import encode_bid


def bid(sw: TickedSwarm, sender: int, s: np.ndarray, mission: str = "m1") -> bytes:
    m = sw.scn.n_tasks
    return encode_bid(BidMessage(sender, np.zeros(m), np.full(m, -1, dtype=np.int32), s, "H2"), mission)


def test_a_relayed_stamp_at_the_maximum_is_refused_and_counted_against_its_sender():
    sw = TickedSwarm(generate("uniform", 3, 8, seed=2))
    sw.converge()
    a0 = sw.daemons["a0"]
    s = sw.daemons["a1"].run_.state.s.copy()
    s[1] += 1
    s[2] = MAX_STAMP
    sw.orch.put(KEYS.bid("a1"), bid(sw, 1, s))
    sw.run(0.05)
    assert a0.counters["forged_stamp/a1"] == 1 and a0.counters["invalid"] == 1
    assert a0.run_.state.s.max() < MAX_STAMP
    sw.converge()
    assert all(d.run_.state.s.max() < MAX_STAMP for d in sw.daemons.values())


def test_a_second_daemon_of_a_live_id_refuses_to_start():
    sw = TickedSwarm(generate("uniform", 2, 4, seed=1))
    twin = AgentDaemon(AgentConfig(id="a0", swarm=KEYS.swarm), sw.bus.open(), clock=sw.clock, wall=lambda: EPOCH)
    with pytest.raises(DuplicateId, match="'a0' is already live in swarm"):
        twin.start()


def test_a_daemon_still_starting_holds_the_id_and_goes_live_only_once_it_can_speak():
    """A daemon declares ``alive/<id>`` last, after fetching the mission (the others count an agent
    whose token appeared as live before its first word). While it is still starting, its holder
    token alone refuses a second daemon of the id."""
    sw = TickedSwarm(generate("uniform", 2, 4, seed=1))
    t = sw.bus.open()
    at_fetch: list[tuple[bool, bool]] = []
    fetch = t.fetch

    def spying_fetch(key_expr: str, timeout_s: float = 1.0) -> list[bytes]:
        at_fetch.append((t.token_live(KEYS.alive("a2"), 1.0), bool(t.live_tokens(KEYS.holder("a2"), 1.0))))
        return fetch(key_expr, timeout_s)

    t.fetch = spying_fetch  # type: ignore[method-assign]
    late = AgentDaemon(AgentConfig(id="a2", swarm=KEYS.swarm), t, clock=sw.clock, wall=lambda: EPOCH)
    late.start()
    assert at_fetch and at_fetch[0] == (False, True)  # holding its id, not yet live
    assert t.token_live(KEYS.alive("a2"), 1.0)

    holder = sw.bus.open()
    holder.declare_token(KEYS.holder("a3", "1" * 16))  # a daemon of a3 between its two tokens
    twin = AgentDaemon(AgentConfig(id="a3", swarm=KEYS.swarm), sw.bus.open(), clock=sw.clock, wall=lambda: EPOCH)
    with pytest.raises(DuplicateId, match="'a3' is already live in swarm"):
        twin.start()


@pytest.mark.parametrize("first_larger", [True, False])
def test_of_twins_that_both_started_the_larger_nonce_stops(first_larger):
    """Two daemons of a0 hold ``alive/a0`` (the second's start question answered "not held", as
    when both ask at once): each one's check finds the other's holder token; only the larger
    nonce stops, with the one-line refusal, whichever started first."""
    sw = TickedSwarm(generate("uniform", 2, 4, seed=1))
    twin = AgentDaemon(AgentConfig(id="a0", swarm=KEYS.swarm), sw.bus.open(), clock=sw.clock, wall=lambda: EPOCH)
    twin.fence.taken = lambda: False  # type: ignore[method-assign]
    first = sw.daemons["a0"]  # started, with a random nonce
    twin.fence.nonce = "0" * 16 if first_larger else "f" * 16
    twin.start()
    assert first.fence.holders() == twin.fence.holders() == {first.fence.nonce, twin.fence.nonce}
    results = {"first": first.fence.check(), "twin": twin.fence.check()}
    loser, winner = (first, twin) if first_larger else (twin, first)
    assert results == {"first": first_larger, "twin": not first_larger}
    assert loser.stop.is_set() and "'a0' is already live in swarm" in str(loser.twin) and "same time" in str(loser.twin)
    assert not winner.stop.is_set() and winner.twin is None


def test_another_daemons_bid_on_our_own_key_is_a_twin_bid_junk_is_not():
    sw = TickedSwarm(generate("uniform", 2, 4, seed=1))
    sw.converge()
    a0 = sw.daemons["a0"]
    sw.orch.put(KEYS.bid("a0"), b"\x81junk")
    sw.run(0.05)
    assert a0.counters["twin_bid"] == 0
    s = a0.run_.state.s.copy()
    sw.orch.put(KEYS.bid("a0"), bid(sw, 0, s))
    sw.run(0.05)
    assert a0.counters["twin_bid/a0"] == 1


def test_bids_of_a_mission_not_read_yet_are_early_a_strangers_foreign():
    sw = TickedSwarm(generate("uniform", 3, 8, seed=2))
    sw.converge()
    a0 = sw.daemons["a0"]
    s = sw.daemons["a1"].run_.state.s.copy() + 1
    sw.orch.put(KEYS.bid("a1"), bid(sw, 1, s, mission="m2"))  # overtakes its mission
    sw.orch.put(KEYS.bid("a2"), bid(sw, 2, s, mission="zz"))  # a mission nobody announces
    sw.run(0.05)
    sw.publish(sw.next_mission("m2"))
    sw.run(2.5)
    c = a0.counters
    assert c.get("foreign_mission/a1", 0) == 0 and c["early"] >= 1
    assert c["foreign_mission/a2"] == 1


def test_a_late_big_bid_after_a_small_mission_is_stale_not_oversize():
    sw = TickedSwarm(generate("uniform", 3, 60, seed=2))
    sw.converge()
    old = sw.bids[-1][2]
    small = generate("uniform", 3, 4, seed=3)
    sw.publish(sw.next_mission("m2", small))
    sw.run(0.05)
    sender = sw.bids[-1][1].rsplit("/", 1)[1]
    receiver = next(a for a in sw.daemons if a != sender)
    sw.orch.put(KEYS.bid(sender), old)
    sw.run(0.05)
    c = sw.daemons[receiver].counters
    assert c.get("oversize", 0) == 0 and c[f"stale_mission/{sender}"] >= 1


def test_a_bigger_next_missions_first_bid_before_its_mission_is_early_not_oversize():
    sw = TickedSwarm(generate("uniform", 3, 4, seed=2))
    sw.converge()
    big = generate("uniform", 3, 80, seed=3)
    m = big.n_tasks
    s = np.full(3, 10**12, dtype=np.int64)
    early = encode_bid(BidMessage(1, np.zeros(m), np.full(m, -1, dtype=np.int32), s, "H2"), "m2")
    sw.orch.put(KEYS.bid("a1"), early)  # over the small mission's cap
    sw.run(0.05)
    sw.publish(sw.next_mission("m2", big))
    sw.run(2.5)
    c = sw.daemons["a0"].counters
    assert c.get("oversize", 0) == 0 and c["early"] >= 1
