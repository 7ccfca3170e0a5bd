"""A zenoh subscription with ``keep`` holds at most that many samples for a callback that is busy,
dropping the oldest (zenoh's ``RingChannel``), and delivers in order; without ``keep`` zenoh queues
every sample (the agent's event keys use ``keep``: docs/daemon.md, "Memory")."""

from __future__ import annotations

import threading
import time

import pytest

from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

pytestmark = pytest.mark.zenoh
KEY = "ring-test/mission"
PUTS = 200


def flood_a_busy_callback(keep: int | None) -> list[int]:
    """A callback that blocks on its first sample while ``PUTS`` more are put; what it got, in order."""
    router, endpoint = loopback_router()
    opts = ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True)
    sender, receiver = ZenohTransport.open(opts), ZenohTransport.open(opts)
    release, got, seen = threading.Event(), [], []

    def on(key: str, payload: bytes) -> None:
        got.append(int(payload))
        if len(got) == 1:
            release.wait(10)

    try:
        receiver.subscribe(KEY, on, keep=keep)
        receiver.subscribe(KEY, lambda key, payload: seen.append(int(payload)))  # what reached the session
        deadline = time.monotonic() + 10
        while not got:  # until the subscription reached the sender (and blocked on its first)
            assert time.monotonic() < deadline, "never heard the first put"
            sender.put(KEY, b"0")
            time.sleep(0.05)
        for i in range(1, PUTS + 1):
            sender.put(KEY, str(i).encode())
        deadline = time.monotonic() + 10
        while not seen or seen[-1] != PUTS:  # every put reached the receiving session (and so the ring)
            assert time.monotonic() < deadline, "the puts never all arrived"
            time.sleep(0.02)
        release.set()
        deadline = time.monotonic() + 10
        while (not got or got[-1] != PUTS) and time.monotonic() < deadline:
            time.sleep(0.02)
        return got[1:]  # delivered in order: nothing comes after the last put
    finally:
        release.set()
        for t in (sender, receiver, router):
            t.close()


def test_a_ring_subscription_keeps_only_the_newest_samples_for_a_busy_callback():
    got = flood_a_busy_callback(keep=8)
    assert got and got[-1] == PUTS, got  # the newest is never dropped
    tail = [i for i in got if i > 0]
    assert len(tail) <= 8 + 1, tail  # the ring, and at most one taken before the callback blocked
    assert tail == sorted(tail), tail  # in order


def test_without_keep_zenoh_queues_every_sample_for_a_busy_callback():
    got = [i for i in flood_a_busy_callback(keep=None) if i > 0]
    assert got == list(range(1, PUTS + 1))


def test_close_waits_for_a_ring_subscriptions_thread_to_end():
    """A ring subscription's thread still in its callback when the transport closes has ended when
    ``close`` returns: a thread left waking in zenoh's code while the interpreter finalizes
    aborts the process (SIGABRT) instead of letting it exit with its code."""
    router, endpoint = loopback_router()
    opts = ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True)
    sender, receiver = ZenohTransport.open(opts), ZenohTransport.open(opts)
    entered = threading.Event()

    def on(key: str, payload: bytes) -> None:
        entered.set()
        time.sleep(0.5)

    try:
        receiver.subscribe(KEY, on, keep=4)
        rings = [t for t in threading.enumerate() if t.name == f"ring {KEY}"]
        assert len(rings) == 1
        deadline = time.monotonic() + 10
        while not entered.is_set():
            assert time.monotonic() < deadline, "never heard the put"
            sender.put(KEY, b"0")
            time.sleep(0.05)
        receiver.close()
        assert not rings[0].is_alive()
    finally:
        for t in (sender, receiver, router):
            t.close()
