"""Plans under ``aicbba deploy init``'s mutual TLS and access control: a robot with its agent's
identity files reads its own plan and no other; only the orchestrator's identity reads the whole
swarm (``swarm status``); an agent's identity cannot put another agent's plan, report progress
for another agent's robot, nor join as another agent; a newcomer's own identity joins (docs/live.md)."""

from __future__ import annotations

import secrets
import time

import pytest

from aicbba_daemon.client import Robot
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.live_view import SwarmWatch
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.joins import Join, encode_join
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.plans import Plan, Progress, encode_plan, encode_progress
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd, start_listening

pytestmark = pytest.mark.zenoh
SCN = generate("uniform", 3, 9, seed=5)
IDS = list(SCN.agent_ids)


def test_robots_read_only_their_own_plan_and_the_orchestrator_reads_all(tmp_path) -> None:
    swarm = f"secplan-{secrets.token_hex(3)}"
    procs = Processes(tmp_path)
    transport = None

    def router(endpoint: str) -> list[str]:
        init([*IDS, "r9"], endpoint, tmp_path, swarm=swarm, force=True)  # r9: a robot that joins later
        return router_cmd(["-c", str(tmp_path / "router.json5")])

    try:
        start_listening(procs, "router", router, scheme="tls")
        transport = open_client(ZenohOptions(config=str(tmp_path / "orchestrator.json5")))
        driver = Driver(transport, swarm, tuple(IDS))
        for aid in IDS:
            procs.start(aid, agent_cmd(aid, swarm, ["-c", str(tmp_path / f"{aid}.json5")]))
        driver.wait_alive(60, procs)
        run = driver.run(SCN, options(), timeout_s=60)
        assert run.converged
        with Robot("a1", swarm=swarm, config=str(tmp_path / "a1.json5")) as robot:
            deadline = time.monotonic() + 20
            plan = robot.plan(timeout=20)
            while not plan.agreed and time.monotonic() < deadline:
                time.sleep(0.05)
                plan = robot.plan()
            assert plan.agreed and [t.id for t in plan.tasks] == run.assignment["a1"]
            # a1's robot puts a plan on a2's key: the router drops it (a2's robot never sees it)
            forged = Plan(agent="a2", mission=plan.mission, revision=2**52, agreed=True, digest="0" * 16, tasks=())
            with Robot("a2", swarm=swarm, config=str(tmp_path / "a2.json5")) as victim:
                before = victim.plan(timeout=20)
                for _ in range(20):
                    robot.transport.put(SwarmKeys(swarm).plan("a2"), encode_plan(forged))
                    time.sleep(0.02)
                assert victim.plan().revision == before.revision < 2**52
            # a1's robot reports progress for a2: dropped by the router; its own report holds
            with Robot("a2", swarm=swarm, config=str(tmp_path / "a2.json5")) as victim:
                victim_plan = victim.plan(timeout=20)
            if victim_plan.tasks:
                forged_progress = Progress(
                    agent="a2", mission=plan.mission, event="started", task=victim_plan.tasks[-1].id
                )
                for _ in range(20):
                    robot.transport.put(SwarmKeys(swarm).progress("a2"), encode_progress(forged_progress))
                    time.sleep(0.02)
                forged_report = Progress(agent="a2", mission=plan.mission, event="report", position=(0.0, 0.0))
                for _ in range(20):
                    robot.transport.put(SwarmKeys(swarm).progress("a2"), encode_progress(forged_report))
                    time.sleep(0.02)
                with Robot("a2", swarm=swarm, config=str(tmp_path / "a2.json5")) as victim:
                    a2_plan = victim.plan(timeout=20)
                assert all(t.state == "planned" for t in a2_plan.tasks) and a2_plan.at is None
            if plan.tasks:
                own = robot.started(plan.tasks[-1].id, timeout=20)  # the positive control: its own key
                assert own.tasks[0].state == "executing"
        with Robot("a2", swarm=swarm, config=str(tmp_path / "a1.json5")) as nosy:  # a1's files, a2's plan
            with pytest.raises(TimeoutError):
                nosy.plan(timeout=2.0)
        watch = SwarmWatch(transport, SwarmKeys(swarm)).start()
        watch.settled_in(5.0)
        view = watch.view()
        assert view["agreed"] and view["exit_code"] == 0
        # the same allocation (a1's started task now first in its path)
        assert {a: sorted(v["plan"]) for a, v in view["agents"].items()} == {
            a: sorted(p) for a, p in run.assignment.items()
        }
        # a1's identity cannot join as r9 (the router drops its put on join/r9) ...
        forged = encode_join(Join("r9", {"id": "r9", "start": [0.0, 0.0]}))
        with Robot("a1", swarm=swarm, config=str(tmp_path / "a1.json5")) as robot:
            for _ in range(20):
                robot.transport.put(SwarmKeys(swarm).join("r9"), forged)
                time.sleep(0.02)
        until = time.monotonic() + 1.5
        while time.monotonic() < until:  # the window in which a join would have been derived
            assert watch.view()["mission"] == view["mission"]
            time.sleep(0.1)
        # ... and r9's own identity, with its robot's description, joins the live mission
        procs.start("r9", agent_cmd("r9", swarm, ["-c", str(tmp_path / "r9.json5"), "--start", "10,10"]))
        deadline = time.monotonic() + 30
        while True:
            joined = watch.view()
            if joined["mission"] != view["mission"] and joined["agreed"] and "r9" in joined["agents"]:
                if joined["agents"]["r9"]["state"] == "live":
                    break
            assert time.monotonic() < deadline, joined
            time.sleep(0.1)
        assert not joined["conflicts"] and set(joined["agents"]) == {*IDS, "r9"}
    finally:
        procs.stop_all()
        if transport is not None:
            transport.close()
