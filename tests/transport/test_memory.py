"""The in-memory transport: key matching, pub/sub, liveliness tokens and queryables like Zenoh's."""

from __future__ import annotations

import pytest

from aicbba_daemon.transport.memory import MemoryBus, key_matches


@pytest.mark.parametrize(
    "expr, key, ok",
    [
        ("a/b", "a/b", True),
        ("a/*", "a/b", True),
        ("a/*", "a/b/c", False),
        ("a/**", "a/b/c", True),
        ("a/**", "a", True),
        ("a/*/c", "a/x/c", True),
        ("a/*/c", "a/x/d", False),
        ("b/*", "a/b", False),
    ],
)
def test_key_matches(expr, key, ok):
    """``*`` matches one chunk, ``**`` any number of chunks."""
    assert key_matches(expr, key) is ok


def test_pub_sub_and_tokens():
    """Puts reach matching subscribers of every session; tokens show history and vanish on close."""
    bus = MemoryBus()
    a, b = bus.open(), bus.open()
    got, events = [], []
    b.subscribe("x/*", lambda k, p: got.append((k, p)))
    a.put("x/1", b"hi")
    a.put("y/1", b"no")
    assert got == [("x/1", b"hi")]
    a.declare_token("alive/a")
    b.watch_tokens("alive/*", lambda k, alive: events.append((k, alive)))
    assert events == [("alive/a", True)]
    a.close()
    assert events[-1] == ("alive/a", False)
    a.put("x/2", b"closed")
    assert len(got) == 1


def test_fetch_from_queryable():
    """A fetch collects the replies of matching queryables; a None reply is no reply."""
    bus = MemoryBus()
    a, b = bus.open(), bus.open()
    a.serve("m", lambda: b"mission")
    a.serve("n", lambda: None)
    assert b.fetch("m") == [b"mission"]
    assert b.fetch("n") == []


def test_a_payload_over_max_bytes_reaches_the_callback_as_the_shared_marker():
    """Oversize payloads are never handed over (nor, over Zenoh, copied): the callback gets one
    shared buffer one byte over the cap, which the receiver counts as oversize."""
    from aicbba_daemon.transport.memory import MemoryBus

    bus = MemoryBus()
    a, b = bus.open(), bus.open()
    got: list[bytes] = []
    b.subscribe("k/**", lambda key, p: got.append(p), max_bytes=8)
    a.put("k/x", b"12345678")
    a.put("k/x", b"x" * 1000)
    a.put("k/x", b"y" * 2000)
    assert got[0] == b"12345678" and len(got[1]) == 9 and got[1] is got[2]
