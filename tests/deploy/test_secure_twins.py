"""One daemon per id behind ``deploy init``'s access control: the holder tokens
``alive/<id>/<nonce>`` and the look for a twin pass the router's rules for the id's own
identity, so two daemons with a1's certificate that both passed the start question are fenced
(the larger nonce stops), and another identity cannot ask for a1's holders."""

from __future__ import annotations

import secrets
import time

import pytest

from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Processes, open_client, router_cmd, start_listening

pytestmark = pytest.mark.zenoh
IDS = ["a0", "a1"]


def test_twins_are_fenced_through_the_access_control(tmp_path):
    swarm = f"twin-{secrets.token_hex(3)}"
    procs = Processes(tmp_path)

    def router(endpoint: str) -> list[str]:
        init(IDS, endpoint, tmp_path, swarm=swarm, force=True)
        return router_cmd(["-c", str(tmp_path / "router.json5")])

    daemons: list[AgentDaemon] = []
    other = None
    try:
        start_listening(procs, "router", router, scheme="tls")
        for nonce in ("f" * 16, "0" * 16):  # the first started is the one to stop
            t = open_client(ZenohOptions(config=str(tmp_path / "a1.json5")))
            d = AgentDaemon(AgentConfig(id="a1", swarm=swarm), t)
            d.fence.nonce = nonce
            if daemons:  # the race: the second's start question answers "not held"
                d.fence.taken = lambda: False  # type: ignore[method-assign]
            d.start()
            daemons.append(d)
        deadline = time.monotonic() + 10
        while not daemons[0].stop.is_set():
            assert time.monotonic() < deadline, "the twin with the larger nonce was never fenced"
            time.sleep(0.05)
        assert not daemons[1].stop.is_set() and daemons[1].twin is None
        assert "already live in swarm" in str(daemons[0].twin)
        other = open_client(ZenohOptions(config=str(tmp_path / "a0.json5")))
        assert other.live_tokens(SwarmKeys(swarm).holder("a1"), 1.0) == []  # a0 may not ask for a1's holders
        assert other.token_live(SwarmKeys(swarm).alive("a1"), 1.0)  # but sees a1 alive
    finally:
        for d in daemons:
            d.stop.set()
            d.transport.close()
        if other is not None:
            other.close()
        procs.stop_all()
