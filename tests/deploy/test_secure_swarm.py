"""The identities of ``aicbba deploy init`` on loopback: a mission over mutual TLS and access
control, and each refusal (no certificate, another CA, an agent speaking for another or
announcing a mission). Real processes: ``aicbba router -c DIR/router.json5`` and agent daemons
``-c DIR/<id>.json5``; the orchestrator is this test's own session with ``orchestrator.json5``.
"""

from __future__ import annotations

import secrets
import time

import numpy as np
import pytest

from aicbba_daemon.algorithms.improve import improve_paths
from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.scoring import assignment_from_paths, paths_from_assignment
from aicbba_daemon.daemon.orchestrator import make_mission
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.deploy import init
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.beats import Beat, encode_beat
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.phases import encode_phase
from aicbba_daemon.transport.wire import Status, encode_bid, encode_mission, encode_status
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

from .driver import (
    ROOT,
    Driver,
    Processes,
    agent_cmd,
    heard_after,
    open_client,
    options,
    router_cmd,
    start_listening,
)

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 4, 12, seed=3)
IDS = list(SCN.agent_ids)
FAIL_FAST = ("connect/timeout_ms:1500",)


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """A router with router.json5, the four agents with their own identities, the orchestrator session."""
    d = tmp_path_factory.mktemp("ids")
    swarm = f"sec-{secrets.token_hex(3)}"
    procs = Processes(d)
    transport = None

    def router(endpoint: str) -> list[str]:
        init(IDS, endpoint, d, swarm=swarm, force=True)
        return router_cmd(["-c", str(d / "router.json5")])

    try:
        ep = start_listening(procs, "router", router, scheme="tls")
        transport = open_client(ZenohOptions(config=str(d / "orchestrator.json5")))
        driver = Driver(transport, swarm, tuple(IDS))
        for aid in IDS:
            procs.start(aid, agent_cmd(aid, swarm, ["-c", str(d / f"{aid}.json5")]))
        driver.wait_alive(60, procs)
        yield driver, d, ep, swarm
    finally:
        procs.stop_all()
        if transport is not None:
            transport.close()


@pytest.fixture(scope="module")
def open_swarm(tmp_path_factory):
    """The same four agents on a plain TCP router without access control (the comparison)."""
    d = tmp_path_factory.mktemp("open")
    swarm = f"open-{secrets.token_hex(3)}"
    procs = Processes(d)
    transport = None
    try:
        ep = start_listening(procs, "router", lambda e: router_cmd(["-l", e, "--no-multicast-scouting"]))
        flags = ["-e", ep, "--no-multicast-scouting"]
        transport = open_client(ZenohOptions(connect=(ep,), no_multicast_scouting=True))
        driver = Driver(transport, swarm, tuple(IDS))
        driver.endpoint = ep
        for aid in IDS:
            procs.start(aid, agent_cmd(aid, swarm, flags))
        driver.wait_alive(60, procs)
        yield driver
    finally:
        procs.stop_all()
        if transport is not None:
            transport.close()


def test_mission_converges_over_tls_and_access_control(secure, open_swarm, record_property):
    """The secured swarm reaches the in-process CBBA assignment, as the open one does on the same
    scenario; both times to converge are recorded (not asserted: the machine is shared)."""
    driver, *_ = secure
    expected = solve(SCN, "cbba", "H2").assignment
    times = {}
    for name, drv in (("open", open_swarm), ("tls_acl", driver)):
        runs = [drv.run(SCN, options(), timeout_s=60) for _ in range(3)]
        assert all(r.converged for r in runs), name
        assert all(r.assignment == expected for r in runs), name
        times[name] = [round(r.time_to_converge_s, 4) for r in runs]
        record_property(f"time_to_converge_s_{name}", times[name])
    print("time to converge (s):", times)


def test_session_without_certificate_cannot_connect(secure):
    """Plain TCP-style client config and a TLS client that trusts the CA but shows no certificate."""
    _, d, ep, _ = secure
    with pytest.raises(ConnectionError):
        ZenohTransport.open(ZenohOptions(connect=(ep,), no_multicast_scouting=True, cfg=FAIL_FAST))
    no_cert = (f'transport/link/tls/root_ca_certificate:"{d / "ca.pem"}"', *FAIL_FAST)
    with pytest.raises(ConnectionError):
        ZenohTransport.open(ZenohOptions(connect=(ep,), no_multicast_scouting=True, cfg=no_cert))
    ok = ZenohTransport.open(ZenohOptions(config=str(d / "a0.json5"), cfg=FAIL_FAST))
    assert ok.session.info.routers_zid()
    ok.close()


def test_certificate_of_another_ca_is_refused(secure, tmp_path):
    """A client that trusts the router but presents an a0 certificate issued by another CA."""
    _, d, ep, _ = secure
    init(IDS, ep, tmp_path)
    trust_ours = (f'transport/link/tls/root_ca_certificate:"{d / "ca.pem"}"', *FAIL_FAST)
    with pytest.raises(ConnectionError):
        ZenohTransport.open(ZenohOptions(config=str(tmp_path / "a0.json5"), cfg=trust_ours))


def forgeries(swarm: str, mission_id: str) -> dict[str, bytes]:
    """What a1's identity tries: a2 claiming every task, a2's settled status, beat and phase
    message, a mission of its own."""
    m, n = SCN.n_tasks, SCN.n_agents
    now = int(time.time() * 1000)
    bid = encode_bid(
        BidMessage(
            sender=2,
            y=np.full(m, 1e9),
            z=np.full(m, 2, dtype=np.int32),
            s=np.full(n, now, dtype=np.int64),
            heuristic="H2",
        ),
        mission_id,
    )
    status = encode_status(
        Status(mission_id=mission_id, agent="a2", index=2, digest="0" * 16, rounds=1, settled=True, heuristic="H2")
    )
    own = make_mission(generate("uniform", 4, 12, seed=99), options())
    beat = encode_beat(Beat(mission_id=mission_id, sender=2, digest="0" * 16, rev=99, stamp=now))
    phase = encode_phase(mission_id, {"key": "0" * 16, "agent": 2, "round": 0, "final": 0, "path": [], "bids": []})
    k = SwarmKeys(swarm)
    forged = {k.bid("a2"): bid, k.status("a2"): status, k.beat("a2"): beat, k.phase("a2"): phase}
    return {**forged, k.mission: encode_mission(own)}


def attack(
    attacker: ZenohTransport,
    listener: ZenohTransport,
    forged: dict[str, bytes],
    rounds: int = 20,
    marker_listener: ZenohTransport | None = None,
) -> list:
    """The attacker puts every forgery ``rounds`` times, between markers on its own bid key that
    must arrive (at ``marker_listener``, default the listener: the orchestrator's identity hears
    no bids); the listener hears mission, bids, beats and statuses. Returns what it heard.

    With a separate marker listener, the closing marker shows the router has taken in every
    forgery; then the listener waits for a beat of every agent sent after that, so that any
    forgery the router had let through to it would have arrived before."""
    heard: list = []
    keys = SwarmKeys(next(iter(forged)).split("/")[1])
    for expr in (keys.mission, keys.bid(), keys.status(), keys.beat(), keys.phase()):
        listener.subscribe(expr, lambda key, p: heard.append((key, p)))
    markers = heard
    if marker_listener is not None:
        markers = []
        marker_listener.subscribe(keys.bid("a1"), lambda key, p: markers.append((key, p)))

    def forge() -> None:
        for _ in range(rounds):
            for key, payload in forged.items():
                attacker.put(key, payload)

    heard_after(attacker, markers, keys.bid("a1"), forge)
    if marker_listener is not None:
        since, deadline = len(heard), time.monotonic() + 30
        while not {keys.beat(a) for a in IDS} <= {key for key, _ in heard[since:]}:
            assert time.monotonic() < deadline, "the agents' beats stopped"
            time.sleep(0.05)
    return heard


def test_a1_cannot_speak_for_a2_or_announce_a_mission(secure):
    """During a mission, a session with a1's identity puts a2's bid and status and a mission of its
    own, and serves a mission queryable: the router drops all of it (a session with the
    orchestrator's identity, which hears the real statuses, gets none of it; a late joiner's query
    gets only the orchestrator's mission), the agents stay on the real mission and the result is
    the undisturbed one."""
    driver, d, _, swarm = secure
    driver.publish(SCN, options())
    mission_id = driver.monitor.mission.mission_id
    attacker = open_client(ZenohOptions(config=str(d / "a1.json5")))
    listener = open_client(ZenohOptions(config=str(d / "orchestrator.json5")))
    late_joiner = open_client(ZenohOptions(config=str(d / "a3.json5")))
    try:
        forged = forgeries(swarm, mission_id)
        attacker.serve(SwarmKeys(swarm).mission, lambda: forged[SwarmKeys(swarm).mission])
        heard = attack(attacker, listener, forged, marker_listener=late_joiner)
        fetched = late_joiner.fetch(SwarmKeys(swarm).mission, 1.0)
    finally:
        for t in (attacker, listener, late_joiner):
            t.close()
    assert any(key.endswith("/beat/a0") for key, _ in heard)  # the listener hears real beats
    assert not [p for _, p in heard if p in forged.values()]
    assert forged[SwarmKeys(swarm).mission] not in fetched and fetched == [driver.payload]
    result = driver.wait(timeout_s=60)
    assert result.converged and result.assignment == solve(SCN, "cbba", "H2").assignment
    assert driver.mission_ids() == {mission_id}


def test_a1_own_key_goes_through_to_an_agent(secure):
    """The control of the test above: a1's identity is connected and its own bid key reaches a
    subscriber with an agent identity (so the drops above are the rules, not a dead session)."""
    _, d, _, swarm = secure
    attacker = open_client(ZenohOptions(config=str(d / "a1.json5")))
    listener = open_client(ZenohOptions(config=str(d / "a3.json5")))
    try:
        forged = forgeries(swarm, "no-such-mission")
        heard = attack(attacker, listener, forged, rounds=5)
        heard_after(attacker, heard, SwarmKeys(swarm).phase("a1"), lambda: None)  # its own phase key too
    finally:
        attacker.close()
        listener.close()
    assert (SwarmKeys(swarm).bid("a1"), b"marker-from-a1") in heard
    assert (SwarmKeys(swarm).phase("a1"), b"marker-from-a1") in heard
    assert not [p for _, p in heard if p in forged.values()]  # a2's phase key among them


def test_without_access_control_the_forgeries_arrive():
    """On a router without access control the same forgeries reach a listener (the attack is real)."""
    router, ep = loopback_router()
    swarm = f"open-{secrets.token_hex(3)}"
    opts = ZenohOptions(connect=(ep,), no_multicast_scouting=True)
    attacker, listener = ZenohTransport.open(opts), ZenohTransport.open(opts)
    try:
        forged = forgeries(swarm, "m")
        heard = attack(attacker, listener, forged, rounds=3)
    finally:
        attacker.close()
        listener.close()
        router.close()
    assert set(forged.values()) <= {p for _, p in heard}


def swarm_run_cli(scenario_file, *flags: str) -> tuple[int, dict, str]:
    import json
    import subprocess
    import sys

    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "aicbba_cli.main",
            "swarm",
            "run",
            str(scenario_file),
            "--no-spawn",
            "--heuristic",
            "H2",
            "--json",
            "--timeout",
            "60",
            "--startup-timeout",
            "30",
            *flags,
        ],
        capture_output=True,
        text=True,
        timeout=150,
        cwd=str(ROOT),
    )
    return res.returncode, (json.loads(res.stdout) if res.stdout.strip() else {}), res.stderr


def test_swarm_run_cli_with_the_orchestrator_identity(secure, open_swarm, tmp_path, record_property):
    """``aicbba swarm run FILE --no-spawn -c DIR/orchestrator.json5 --swarm NAME`` runs the mission on
    the secured daemons, as ``-e tcp/...`` does on the open ones; both converge to the same result:
    the improvement phase's (on by default, over each agent's own ``phase/<id>``) from plain CBBA's."""
    driver, d, _, swarm = secure
    f = tmp_path / "scn.json"
    f.write_text(SCN.dumps())
    code, result, err = swarm_run_cli(f, "-c", str(d / "orchestrator.json5"), "--swarm", swarm)
    assert code == 0, err[-2000:]
    plain = paths_from_assignment(SCN, solve(SCN, "cbba", "H2").assignment)
    improved = assignment_from_paths(SCN, improve_paths(SCN.problem, plain, incremental=False).paths)
    assert result["converged"] and result["assignment"] == improved
    assert result["metrics"]["improve"]["messages_sent"] > 0
    open_code, open_result, err = swarm_run_cli(f, "-e", open_swarm.endpoint, "--swarm", open_swarm.keys.swarm)
    assert open_code == 0, err[-2000:]
    assert open_result["assignment"] == result["assignment"]
    for name, r in (("tls_acl", result), ("open", open_result)):
        record_property(f"cli_time_to_converge_s_{name}", r["metrics"]["time_to_converge_s"])
    print(
        "swarm run time_to_converge_s: tls_acl",
        result["metrics"]["time_to_converge_s"],
        "open",
        open_result["metrics"]["time_to_converge_s"],
    )
