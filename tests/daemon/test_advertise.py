"""Publishers are declared ahead: a daemon declares the keys it puts on at its start, before its
token says it is there, and a zenoh transport's first put on an advertised key declares nothing
new (a publisher declared in the middle of a mission's first burst stalls the session's link:
docs/daemon.md, "Where the time goes")."""

from __future__ import annotations

import time

import pytest

from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus, MemoryTransport
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

KEYS = SwarmKeys("adv")


class Recording(MemoryTransport):
    """A memory transport that records the order of advertise, declare_token and put."""

    def __init__(self, bus: MemoryBus) -> None:
        super().__init__(bus)
        self.calls: list[tuple[str, tuple[str, ...]]] = []

    def advertise(self, *keys: str) -> None:
        self.calls.append(("advertise", keys))

    def declare_token(self, key: str) -> None:
        self.calls.append(("token", (key,)))
        super().declare_token(key)

    def put(self, key: str, payload: bytes) -> None:
        self.calls.append(("put", (key,)))
        super().put(key, payload)


def test_a_daemon_advertises_its_bid_beat_and_status_keys_before_its_token():
    t = Recording(MemoryBus())
    AgentDaemon(AgentConfig(id="a3", swarm=KEYS.swarm), t).start()
    keys = (KEYS.bid("a3"), KEYS.beat("a3"), KEYS.status("a3"), KEYS.join("a3"), KEYS.phase("a3"))
    advertised = ("advertise", keys)
    assert advertised in t.calls
    assert t.calls.index(advertised) < t.calls.index(("token", (KEYS.alive("a3"),)))
    assert "put" not in [kind for kind, _ in t.calls[: t.calls.index(advertised)]]


@pytest.mark.zenoh
def test_zenoh_put_on_an_advertised_key_uses_the_publisher_declared_ahead():
    router, endpoint = loopback_router()
    opts = ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True)
    sender, receiver = ZenohTransport.open(opts), ZenohTransport.open(opts)
    try:
        got: list[bytes] = []
        receiver.subscribe(KEYS.bid(), lambda k, p: got.append(p))
        sender.advertise(KEYS.bid("a0"), KEYS.beat("a0"))
        declared = dict(sender._publishers)
        assert set(declared) == {KEYS.bid("a0"), KEYS.beat("a0")}
        for _ in range(50):  # until the subscriber's declaration reached the sender
            sender.put(KEYS.bid("a0"), b"x")
            if got:
                break
            time.sleep(0.05)
        assert got and got[0] == b"x"
        assert sender._publishers == declared  # the put declared nothing new
        sender.put(KEYS.status("a0"), b"y")  # a key not advertised is declared at its first put
        assert set(sender._publishers) == {*declared, KEYS.status("a0")}
    finally:
        for t in (sender, receiver, router):
            t.close()
