"""The daemon's bounded inbox: newest bid per sender, rate caps, size bounds, per-key counters."""

from __future__ import annotations

import os
from collections import Counter

from aicbba_daemon.core.cbba import digest
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.buckets import TokenBucket
from aicbba_daemon.daemon.inbox import FOREIGN_GRACE_S, MAX_EVENTS, MAX_KEYED, Inbox
from aicbba_daemon.daemon.mission import MissionRun
from aicbba_daemon.transport.wire import MAX_COUNTERS, MAX_MISSION_BYTES, Mission, Status, decode_status, encode_status


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def inbox(**kw) -> tuple[Inbox, Clock]:
    clock = Clock()
    box = Inbox("a0", clock, **kw)
    box.set_mission(frozenset({"a0", "a1", "a2"}), 1000)
    return box, clock


def test_token_bucket_refills_at_its_rate():
    """A bucket gives its burst at once, then ``rate`` tokens per second, never more than the burst."""
    b = TokenBucket(10.0, 3.0, 0.0)
    assert [b.take(0.0) for _ in range(4)] == [True, True, True, False]
    assert b.take(0.1) and not b.take(0.1)
    assert sum(b.take(100.0) for _ in range(10)) == 3


def test_only_the_newest_bid_of_each_sender_is_kept():
    """Many bids of one sender between two ticks leave one slot holding the newest."""
    box, _ = inbox()
    for i in range(50):
        box.on_bid("aicbba/s/bid/a1", b"\x81p%d" % i)
    box.on_bid("aicbba/s/bid/a2", b"\x81q")
    assert box.take_bids(10) == [("a1", b"\x81p49"), ("a2", b"\x81q")]
    assert box.take_bids(10) == []
    assert box.counters()["superseded"] == 49


def test_rate_cap_per_key_counts_and_drops_before_storing():
    """Beyond the burst a sender's bids are refused and counted as rate_limited_bid on its key;
    another sender is unaffected; the bucket refills with time."""
    box, clock = inbox(bid_rate=10.0, bid_burst=5.0)
    for i in range(1000):
        box.on_bid("aicbba/s/bid/a1", b"\x81x%d" % i)
    box.on_bid("aicbba/s/bid/a2", b"\x81fine")
    c = box.counters()
    assert c["rate_limited_bid"] == 995 and c["rate_limited_bid/a1"] == 995
    assert "rate_limited_bid/a2" not in c
    assert dict(box.take_bids(10)) == {"a1": b"\x81x4", "a2": b"\x81fine"}
    clock.t += 1.0
    box.on_bid("aicbba/s/bid/a1", b"\x81later")
    assert box.take_bids(10) == [("a1", b"\x81later")]


def test_size_bound_and_strangers_are_refused_and_attributed():
    """Oversize payloads, keys of agents outside the mission, and non-bytes are counted per key
    and never stored; our own key is ignored; keys of the previous mission count as stale."""
    box, clock = inbox()
    box.on_bid("aicbba/s/bid/a1", b"\x00" * 1001)
    box.on_bid("aicbba/s/bid/zz", b"abc")
    box.on_bid("aicbba/s/bid/a0", b"mine")
    box.on_bid("aicbba/s/bid/a2", "not bytes")  # type: ignore[arg-type]
    assert "oversize/a1" not in box.counters()  # held: a bigger next mission's bid may overtake it
    clock.t += FOREIGN_GRACE_S
    box.judge_oversize()
    c = box.counters()
    assert c["oversize/a1"] == 1 and c["oversize/a2"] == 1 and c["invalid_bid/zz"] == 1
    assert c["invalid"] == 3 and box.take_bids(10) == []
    box.set_mission(frozenset({"a0", "a1"}), 1000)
    box.on_bid("aicbba/s/bid/a2", b"late")
    c = box.counters()
    assert c["stale_mission/a2"] == 1 and c["invalid"] == 0 and "oversize" not in c


def test_keyed_counters_are_bounded():
    """Random keys cannot grow the per-key counters past MAX_KEYED names (the rest go to kind/*)."""
    box, _ = inbox()
    for i in range(10 * MAX_KEYED):
        box.on_bid(f"aicbba/s/bid/x{i}", b"a")
    c = box.counters()
    assert len([k for k in c if k.startswith("invalid_bid/")]) == MAX_KEYED + 1  # and invalid_bid/*
    assert c["invalid_bid"] == 10 * MAX_KEYED and c["invalid_bid/*"] == 9 * MAX_KEYED


def test_event_queue_is_bounded_and_oversize_missions_refused():
    """Missions and assignments queue up to MAX_EVENTS (the oldest dropped); oversize ones are refused."""
    box, _ = inbox()
    store = box.on_event("mission")
    for i in range(3 * MAX_EVENTS):
        store("aicbba/s/mission", b"\x81" + os.urandom(10) + bytes([i]))
    store("aicbba/s/mission", b"\x00" * (MAX_MISSION_BYTES + 1))
    events = box.take_events(2)
    assert len(events) == 2 and box.ready.is_set()
    events += box.take_events()
    assert len(events) == MAX_EVENTS and events[-1][2][-1] == 3 * MAX_EVENTS - 1
    c = box.counters()
    assert c["overflow"] == 2 * MAX_EVENTS and c["oversize/mission"] == 1


def test_noise_is_refused_by_its_first_byte_without_spending_the_senders_tokens():
    """A payload that does not start like a msgpack map is invalid at once: it neither takes the
    sender's slot nor its rate tokens (a legitimate bid in the slot survives a flood of noise);
    noise on the mission key takes no place in the queue."""
    box, _ = inbox(bid_rate=10.0, bid_burst=5.0)
    box.on_bid("aicbba/s/bid/a1", b"\x81legit")
    for i in range(10_000):
        box.on_bid("aicbba/s/bid/a1", bytes([i % 128]) + b"noise")
    box.on_bid("aicbba/s/bid/a1", b"")
    assert box.take_bids(10) == [("a1", b"\x81legit")]
    c = box.counters()
    assert c["invalid_bid/a1"] == 10_001 and "rate_limited_bid" not in c
    box.on_event("mission")("aicbba/s/mission", b"\x00" * 100)
    assert box.take_events() == [] and box.counters()["invalid_mission/mission"] == 1


def test_missions_have_their_own_queue_and_repeats_queue_once():
    """Junk on the assignment key cannot push a mission out; the same mission put again waits once."""
    box, _ = inbox()
    box.on_event("mission")("aicbba/s/mission", b"\x81mission")
    box.on_event("mission")("aicbba/s/mission", b"\x81mission")
    for i in range(100):
        box.on_event("assignment")("aicbba/s/assignment", b"\x81junk%d" % i)
    events = box.take_events()
    assert events[0][:3] == ("mission", "aicbba/s/mission", b"\x81mission")
    assert [e[0] for e in events] == ["mission"] + ["assignment"] * MAX_EVENTS


def test_a_mission_counts_from_when_it_arrived():
    """Counters restart with a mission from the counts at the moment its message was stored: what
    came while it waited in the queue is the new mission's, what came before is not; bids of the
    new mission's agents that come before it is read are ``early``, not invalid."""
    box, _ = inbox()
    noise = box.on_event("mission")
    noise("aicbba/s/mission", b"\x00before")
    noise("aicbba/s/mission", b"\x81new")
    noise("aicbba/s/mission", b"\x00while-queued")
    box.on_bid("aicbba/s/bid/a3", b"\x81early")  # an agent of the new mission, quicker than us
    ((_, _, _, base),) = box.take_events()
    box.on_bid("aicbba/s/bid/a3", b"\x81while-read")  # taken, not yet read: early too
    box.set_mission(frozenset({"a0", "a1", "a3"}), 1000, base)
    box.read()
    c = box.counters()
    assert c["invalid_mission/mission"] == 1 and c["early"] == 2 and c["invalid"] == 1
    box.on_bid("aicbba/s/bid/a9", b"\x81x")
    assert box.counters()["invalid_bid/a9"] == 1


def test_token_changes_keep_a_vanish_between_two_ticks():
    """A token that vanishes and reappears before the loop looks is reported as both changes."""
    box, _ = inbox()
    box.on_token("aicbba/s/alive/a1", True)
    box.on_token("aicbba/s/alive/a2", True)
    box.on_token("aicbba/s/alive/a2", False)
    box.on_token("aicbba/s/alive/a2", True)
    assert box.take_tokens() == [("a1", True), ("a2", False), ("a2", True)]
    assert box.take_tokens() == []


def test_take_bids_is_bounded_and_rearms():
    """At most ``limit`` bids per take; the rest wait (oldest senders first) and the inbox stays ready."""
    box, _ = inbox()
    box.set_mission(frozenset(f"a{i}" for i in range(10)), 1000)
    for i in range(1, 10):
        box.on_bid(f"aicbba/s/bid/a{i}", b"\x80")
    box.wait(0)
    assert [a for a, _ in box.take_bids(4)] == ["a1", "a2", "a3", "a4"]
    assert box.ready.is_set()
    assert len(box.take_bids(100)) == 5


def test_status_counters_stay_decodable():
    """However many keyed counters pile up, a status carries at most MAX_COUNTERS (the least-hit
    keyed ones dropped), each clipped to the wire's range, and it decodes."""
    scn = generate("uniform", 2, 3, seed=1)
    run = MissionRun(Mission(mission_id="m", scenario=scn.to_json()), scn, 0, "H2", {}, set(), 0.0)
    base = Counter({f"invalid_bid/x{i}": i + 1 for i in range(300)})
    base["bids_sent"] = 2**60
    c = run.status_counters(base)
    assert len(c) == MAX_COUNTERS and c["bids_sent"] == 2**53 and "invalid_bid/x299" in c and "invalid_bid/x0" not in c
    st = Status(
        mission_id="m",
        agent="a0",
        index=0,
        digest=digest(run.state),
        rounds=0,
        settled=False,
        heuristic="H2",
        path=(),
        counters=c,
        quiet_ms=0,
        live=(0,),
        y=run.state.y,
        z=run.state.z,
    )
    assert decode_status(encode_status(st), mission="m", n_agents=2, n_tasks=3).counters == c
