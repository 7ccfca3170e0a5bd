"""Time to converge of the same missions on an open swarm and on one with ``deploy init``'s mutual
TLS and access control: ``python -m tests.deploy.bench_secure [--agents N --tasks M --runs R]``.

Both swarms run at once on loopback (a router process and N agent processes each); the missions
alternate between them, the orchestrator is this process's session (the tests' driver). Prints
the median and range per swarm, and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import secrets
import statistics
import tempfile
from contextlib import ExitStack
from pathlib import Path

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd


def swarm(stack: ExitStack, d: Path, ids: list[str], secure: bool) -> Driver:
    name = f"bench-{secrets.token_hex(3)}"
    procs = Processes(d)
    stack.callback(procs.stop_all)
    if secure:
        init(ids, f"tls/127.0.0.1:{free_port()}", d, swarm=name)
        procs.start("router", router_cmd(["-c", str(d / "router.json5")]))
        opts, flags = ZenohOptions(config=str(d / "orchestrator.json5")), lambda a: ["-c", str(d / f"{a}.json5")]
    else:
        ep = f"tcp/127.0.0.1:{free_port()}"
        procs.start("router", router_cmd(["-l", ep, "--no-multicast-scouting"]))
        opts, flags = (
            ZenohOptions(connect=(ep,), no_multicast_scouting=True),
            lambda a: ["-e", ep, "--no-multicast-scouting"],
        )
    t = open_client(opts)
    stack.callback(t.close)
    driver = Driver(t, name, tuple(ids))
    for a in ids:
        procs.start(a, agent_cmd(a, name, flags(a)))
    driver.wait_alive(120, procs)
    return driver


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--tasks", type=int, default=50)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ns = ap.parse_args()
    scn = generate("uniform", ns.agents, ns.tasks, seed=ns.seed)
    expected = solve(scn, "cbba", "H2").assignment
    times: dict[str, list[float]] = {"open": [], "tls_acl": []}
    with ExitStack() as stack, tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
        drivers = {
            "open": swarm(stack, Path(a), list(scn.agent_ids), False),
            "tls_acl": swarm(stack, Path(b), list(scn.agent_ids), True),
        }
        for drv in drivers.values():
            drv.run(scn, options(), timeout_s=120)  # warm-up, not counted
        for _ in range(ns.runs):
            for name, drv in drivers.items():
                r = drv.run(scn, options(), timeout_s=120)
                assert r.converged and r.assignment == expected, name
                times[name].append(r.time_to_converge_s)
    for name, ts in times.items():
        print(f"{name:8s} median {statistics.median(ts):.3f} s  min {min(ts):.3f}  max {max(ts):.3f}  ({len(ts)} runs)")
    print(
        json.dumps(
            {
                "agents": ns.agents,
                "tasks": ns.tasks,
                "runs": ns.runs,
                **{k: [round(t, 4) for t in v] for k, v in times.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
