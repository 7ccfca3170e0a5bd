"""Issue 17's stamp-poisoning campaign: ``python -m tests.deploy.campaign_insider [--runs 20]``.

For each variant of the forgery (``VARIANTS`` of :mod:`aicbba_daemon.experiments.insider`: one
victim or all, stamps at or just under 2**53, a ramp that starts plausible) a swarm behind
``deploy init``'s mutual TLS and access control runs ``--runs`` missions of different scenarios,
with agent a1's daemon forging the stamps in its first bids of each mission (that module runs
it). Every run is checked here, not by the verdict: converged as one swarm (never split), the
assignment equal to the in-process CBBA's (H2: DMG bids, so the swarm's result is that one), no
task held twice, a1 named (``forged_stamp/a1``) and nobody else, and no honest bid refused (no
other suspicious kind than a previous mission's late statuses). Prints one line per variant and a
JSON summary; exit 1 when any run failed a check.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import tempfile
import time
from pathlib import Path

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.report import suspicious_traffic
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.experiments.insider import VARIANTS
from aicbba_daemon.solve import solve
from aicbba_daemon.transport.zenoh_transport import ZenohOptions

from .driver import Driver, Processes, agent_cmd, open_client, options, router_cmd

IDS = ["a0", "a1", "a2", "a3"]
NAMED = ("agents_forged_stamp",)
INSIDER = ["-m", "aicbba_daemon.experiments.insider"]
COUNTS = {"ramp": 60}


def named(sus: dict) -> set[str]:
    return {k for kind in NAMED for k in sus.get(kind, {})} - {"total"}


def check_run(driver: Driver, seed: int) -> list[str]:
    """One mission; what failed (empty: every check held)."""
    scn = generate("uniform", 4, 12, seed=seed)
    result = driver.run(scn, options(), timeout_s=30)
    deadline = time.monotonic() + 15
    while not named(suspicious_traffic(driver.monitor, scn)) and time.monotonic() < deadline:
        time.sleep(0.05)
    sus = suspicious_traffic(driver.monitor, scn)
    problems = []
    if not result.converged:
        problems.append(f"not converged: {len(result.snapshot.groups)} components")
    held = [t for tasks in result.assignment.values() for t in tasks]
    if len(held) != len(set(held)):
        problems.append("a task held twice")
    if result.assignment != solve(scn, "cbba", "H2").assignment:
        problems.append("assignment differs from in-process CBBA")
    if named(sus) != {"a1"}:
        problems.append(f"named {sorted(named(sus))}: {sus}")
    other = {k: v for k, v in sus.items() if k not in (*NAMED, "stale_mission")}
    if other:
        problems.append(f"other suspicious traffic {other}")
    return problems


def campaign(variant: str, runs: int, first_seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        swarm = f"camp-{secrets.token_hex(3)}"
        ep = f"tls/127.0.0.1:{free_port()}"
        init(IDS, ep, d, swarm=swarm)
        procs, transport = Processes(d), None
        try:
            procs.start("router", router_cmd(["-c", str(d / "router.json5")]))
            transport = open_client(ZenohOptions(config=str(d / "orchestrator.json5")))
            driver = Driver(transport, swarm, tuple(IDS))
            for aid in IDS:
                flags = ["-c", str(d / f"{aid}.json5")]
                if aid == "a1":
                    entry = agent_cmd(aid, swarm, flags)[3:]
                    cmd = [sys.executable, *INSIDER, variant, str(COUNTS.get(variant, 5)), "0,2,3", "--", *entry]
                    procs.start(aid, cmd)
                else:
                    procs.start(aid, agent_cmd(aid, swarm, flags))
            driver.wait_alive(60, procs)
            failures = {}
            for r in range(runs):
                problems = check_run(driver, first_seed + r)
                if problems:
                    failures[first_seed + r] = problems
            return {"variant": variant, "runs": runs, "failed": len(failures), "failures": failures}
        finally:
            procs.stop_all()
            if transport is not None:
                transport.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args()
    out = []
    for variant in args.variants.split(","):
        t0 = time.monotonic()
        row = campaign(variant, args.runs, args.seed)
        row["wall_s"] = round(time.monotonic() - t0, 1)
        out.append(row)
        print(f"{variant:14s} runs {row['runs']:3d}  failed {row['failed']:3d}  ({row['wall_s']} s)", flush=True)
        for seed, problems in row["failures"].items():
            print(f"    seed {seed}: {'; '.join(problems)}", flush=True)
    print(json.dumps(out))
    return 1 if any(r["failed"] for r in out) else 0


if __name__ == "__main__":
    sys.exit(main())
