"""Benchmark of real agent swarms over Zenoh on loopback: convergence time, memory, kill recovery.

    python benchmarks/bench_swarm.py            # full: 10 runs per case, 50x200 three times
    python benchmarks/bench_swarm.py --quick    # 10 runs of the 10x50 cases, one 50x200 run
    python benchmarks/bench_swarm.py --json

Cases (H2 bids, uniform scenarios with seeds 0.., one swarm of processes per case):

- ``10x50``: 10 agents x 50 tasks fault-free; target median time to convergence <= 0.25 s.
- ``10x50 +50ms``: the same with 50 ms latency on every message; target <= 2 s.
- ``50x200``: 50 agent processes x 200 tasks on this machine; must converge.
- ``kill``: 10x50, SIGKILL one agent 1 s after the mission; time from the kill to the survivors'
  last state change (reconvergence) and to the orchestrator's detection of it.
- memory: the largest resident set (VmHWM) of any agent process; target <= 60 MB.

``time to convergence`` runs from the mission's publication to the last state change of any
agent; ``detected`` adds the quiet period after which the orchestrator saw all agents settled.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.faultplan import FaultPlan, ProcessEvent  # noqa: E402
from aicbba_daemon.daemon.orchestrator import Swarm  # noqa: E402
from aicbba_daemon.daemon.watch import wait_alive  # noqa: E402


def peak_rss_mb(swarm: Swarm) -> float:
    """The largest VmHWM (peak resident set) among the swarm's live agent processes, in MB."""
    peak = 0.0
    for proc in swarm.procs.procs.values() if swarm.procs else ():
        try:
            with open(f"/proc/{proc.pid}/status") as f:
                for line in f:
                    if line.startswith("VmHWM"):
                        peak = max(peak, int(line.split()[1]) / 1024)
        except OSError:
            pass
    return peak


def case(n: int, m: int, runs: int, **fault) -> dict:
    """``runs`` missions on one swarm of ``n`` agents: times, rounds, messages, memory."""
    scns = [generate("uniform", n, m, seed) for seed in range(runs)]
    opts = SwarmOptions(heuristic="H2", progress=False, startup_timeout_s=300, timeout_s=300, **fault)
    conv, detect, rounds, msgs, rss, failed = [], [], [], [], 0.0, 0
    with Swarm(scns[0].agent_ids, opts) as swarm:
        startup = swarm.t_alive - swarm.t_spawn
        for scn in scns:
            result, code = swarm.run(scn, opts)
            rss = max(rss, peak_rss_mb(swarm))
            if code:
                failed += 1
                continue
            mm = result["metrics"]
            conv.append(mm["time_to_converge_s"])
            detect.append(mm["time_to_detect_s"])
            rounds.append(mm["rounds"])
            msgs.append(mm["messages_sent"])
    return {
        "agents": n,
        "tasks": m,
        "runs": runs,
        "failed": failed,
        "startup_s": round(startup, 3),
        "median_converge_s": _median(conv),
        "max_converge_s": max(conv, default=None),
        "median_detect_s": _median(detect),
        "median_rounds": _median(rounds),
        "median_messages": _median(msgs),
        "peak_rss_mb": round(rss, 1),
        **fault,
    }


def kill_case(runs: int) -> dict:
    """10x50: kill a3 one second into each mission; time from the kill to reconvergence."""
    opts = SwarmOptions(
        heuristic="H2", progress=False, timeout_s=60, faults=FaultPlan(process=(ProcessEvent(1.0, "kill", "a3"),))
    )
    recon, redetect, failed = [], [], 0
    scns = [generate("uniform", 10, 50, seed) for seed in range(runs)]
    with Swarm(scns[0].agent_ids, opts) as swarm:
        for scn in scns:
            result, code = swarm.run(scn, opts)
            if code == 0 and "reconverge_s" in result["metrics"]:
                recon.append(result["metrics"]["reconverge_s"])
                redetect.append(result["metrics"]["redetect_s"])
            else:
                failed += 1
            swarm.procs.spawn("a3")
            wait_alive(swarm.monitor, set(swarm.agent_ids), 60, swarm.procs)
    return {
        "agents": 10,
        "tasks": 50,
        "runs": runs,
        "failed": failed,
        "median_reconverge_s": _median(recon),
        "max_reconverge_s": max(recon, default=None),
        "median_redetect_s": _median(redetect),
    }


def _median(xs: list) -> float | None:
    return round(statistics.median(xs), 4) if xs else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one 50x200 run")
    ap.add_argument("--runs", type=int, default=10, help="runs per 10x50 case (default 10)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    t0 = time.monotonic()
    out = {"load_before": os.getloadavg()[0]}
    out["10x50"] = case(10, 50, args.runs)
    out["10x50 +50ms"] = case(10, 50, args.runs, latency_ms=50.0)
    out["kill"] = kill_case(args.runs)
    out["50x200"] = case(50, 200, 1 if args.quick else 3)
    out["load_after"] = os.getloadavg()[0]
    out["wall_s"] = round(time.monotonic() - t0, 1)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for name, row in out.items():
        print(f"{name:12s} {row}")


if __name__ == "__main__":
    main()
