"""The beacon puts the latest beat on its own thread every interval (daemon/beacon.py)."""

import threading
import time

from aicbba_daemon.daemon.beacon import Beacon


def started(interval: float) -> tuple[Beacon, list[tuple[float, bytes]]]:
    sent: list[tuple[float, bytes]] = []
    beacon = Beacon(lambda p: sent.append((time.monotonic(), p)), time.monotonic)
    beacon.set(b"one", interval)
    beacon.start()
    return beacon, sent


def wait_for(cond, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_it_beats_every_interval_and_stops():
    beacon, sent = started(0.05)
    try:
        wait_for(lambda: len(sent) >= 4)
    finally:
        beacon.stop()
    gaps = [b[0] - a[0] for a, b in zip(sent, sent[1:])]
    assert all(0.04 <= g <= 0.5 for g in gaps), gaps
    assert not beacon.thread.is_alive()
    n = len(sent)
    time.sleep(0.12)
    assert len(sent) == n


def test_a_new_mission_sends_nothing_until_its_beat_is_set_and_never_spins():
    beacon, sent = started(0.05)
    try:
        wait_for(lambda: len(sent) >= 1)
        beacon.reset()
        n, woke = len(sent), []
        real_wait = beacon._wake.wait
        beacon._wake.wait = lambda t: (woke.append(t), real_wait(t))[1]
        time.sleep(0.2)
        assert len(sent) == n  # no payload: nothing goes out
        assert len(woke) <= 8, woke  # it looks again about once an interval, no busy loop
        beacon.set(b"two", 0.05)
        beacon.send()  # the daemon sends a new mission's first beat inline
        wait_for(lambda: len(sent) >= n + 3)
    finally:
        beacon.stop()
    assert {p for _, p in sent[n:]} == {b"two"}


def test_reset_and_the_same_interval_do_not_wake_the_thread():
    beacon, _ = started(10.0)
    try:
        woken = threading.Event()
        beacon._wake = type(
            "Spy",
            (),
            {
                "set": lambda self: woken.set(),
                "wait": lambda self, t: time.sleep(min(t, 0.01)),
                "clear": lambda self: None,
            },
        )()
        beacon.reset()
        beacon.set(b"again", 10.0)
        assert not woken.is_set()
        beacon.set(b"sooner", 1.0)  # a shorter interval must take effect now
        assert woken.is_set()
    finally:
        beacon._stop.set()
        beacon.thread.join(2.0)
