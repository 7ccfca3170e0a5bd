"""A router per robot group with ``deploy init``'s identities: two routers sharing ``router.pem``
(the second connects to the first), agents split between them, the orchestrator on the first.
The mission converges across both; each router still filters its own clients."""

from __future__ import annotations

import secrets

import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.deploy import init
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, heard_after, open_client, options, router_cmd, start_listening

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 4, 12, seed=4)


def test_two_routers_one_mission_and_each_filters_its_clients(tmp_path):
    ids = list(SCN.agent_ids)
    swarm = f"two-{secrets.token_hex(3)}"
    procs = Processes(tmp_path)
    conf = str(tmp_path / "router.json5")
    sessions = []

    def first(endpoint: str) -> list[str]:
        init(ids, endpoint, tmp_path, swarm=swarm, force=True)
        return router_cmd(["-c", conf])

    try:
        ep0 = start_listening(procs, "r0", first, scheme="tls")
        ep1 = start_listening(procs, "r1", lambda e: router_cmd(["-c", conf, "-l", e, "-e", ep0]), scheme="tls")
        orch = open_client(ZenohOptions(config=str(tmp_path / "orchestrator.json5")))
        sessions.append(orch)
        driver = Driver(orch, swarm, tuple(ids))
        for i, aid in enumerate(ids):
            via = ["-e", ep1] if i >= 2 else []
            procs.start(aid, agent_cmd(aid, swarm, ["-c", str(tmp_path / f"{aid}.json5"), *via]))
        driver.wait_alive(60, procs)
        result = driver.run(SCN, options(), timeout_s=60)
        assert result.converged and result.assignment == solve(SCN, "cbba", "H2").assignment

        keys, heard = SwarmKeys(swarm), []
        listener = open_client(ZenohOptions(config=str(tmp_path / "a0.json5")))  # on r0
        attacker = open_client(ZenohOptions(config=str(tmp_path / "a1.json5"), connect=(ep1,)))  # on r1
        sessions += [listener, attacker]
        listener.subscribe(keys.bid(), lambda key, p: heard.append((key, p)))

        def forge() -> None:
            for _ in range(10):
                attacker.put(keys.bid("a2"), b"forged-a2")
                attacker.put(keys.bid("a1"), b"own-a1")

        heard_after(attacker, heard, keys.bid("a1"), forge)
        assert (keys.bid("a1"), b"own-a1") in heard  # relayed r1 -> r0
        assert (keys.bid("a2"), b"forged-a2") not in heard  # dropped by r1, a1's router
    finally:
        procs.stop_all()
        for s in sessions:
            s.close()
