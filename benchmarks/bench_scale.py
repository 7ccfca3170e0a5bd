"""Scale on one machine: fresh swarms of many agent processes, each result checked independently.

    python benchmarks/bench_scale.py                           # 50 x 200: 20 fresh swarms
    python benchmarks/bench_scale.py --size 100x300 --runs 5 --timeout 120
    python benchmarks/bench_scale.py --json
    python benchmarks/bench_scale.py --hogs 1                  # with one core kept busy meanwhile
    python benchmarks/bench_scale.py --save out/scale          # also keep each scenario and result

Each run is a fresh swarm (new processes, as a fresh ``aicbba swarm run``) on a scenario of the
next family and seed (families in turn: uniform, clustered, depot, tight, loose, hetero; seeds
1..), H1 bids, no injected faults. A run passes when it exits 0, its result passes the
independent check (``experiments.campaign_check``: recomputed from the scenario, conflict-free,
every agent live and agreed) and no agent saw a departure. Reported per run: exit code,
departures, time to converge, the largest gap between two beats any agent sent (how starved
the agents were), and the agents' resident memory in total (VmHWM summed over the agent
processes, read before they stop); then the median time to converge. ``--hogs N`` keeps N busy
loops running through all runs (child processes of this script, stopped by their ids at the end):
a machine already loaded, as CI's is while the suite runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.orchestrator import Swarm  # noqa: E402
from aicbba_daemon.experiments.campaign_check import Expected, check_result  # noqa: E402

FAMILIES = ("uniform", "clustered", "depot", "tight", "loose", "hetero")


def hwm_mb(swarm: Swarm) -> float:
    """The agents' peak resident memory (VmHWM) summed, in MB."""
    total = 0
    for proc in swarm.procs.procs.values() if swarm.procs else ():
        try:
            for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return total / 1024


def one(n: int, m: int, family: str, seed: int, timeout_s: float, save: Path | None = None) -> dict:
    scn = generate(family, n, m, seed=seed)
    opts = SwarmOptions(heuristic="H1", timeout_s=timeout_s, progress=False, startup_timeout_s=120.0)
    t0 = time.monotonic()
    with Swarm(scn.agent_ids, opts) as sw:
        startup = time.monotonic() - t0
        result, code = sw.run(scn, opts)
        memory = hwm_mb(sw)
    m_ = result["metrics"]
    problems = check_result(scn.to_json(), result, Expected(0, live=tuple(scn.agent_ids)))
    if save is not None:  # scenario and result side by side, for any other checker to re-score
        save.mkdir(parents=True, exist_ok=True)
        stem = save / f"{n}x{m}_{family}_{seed}"
        stem.with_suffix(".scenario.json").write_text(json.dumps(scn.to_json()))
        stem.with_suffix(".result.json").write_text(json.dumps(result))
    return {
        "family": family,
        "seed": seed,
        "exit": code,
        "checked": not problems,
        "problems": problems[:3],
        "departures": m_["departures_seen"],
        "time_to_converge_s": m_["time_to_converge_s"],
        "startup_s": round(startup, 2),
        "beat_gap_max_ms": m_.get("beat_gap_max_ms"),
        "agents_hwm_total_mb": round(memory, 1),
        "ok": code == 0 and not problems and m_["departures_seen"] == 0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="50x200")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds from the mission to give up")
    ap.add_argument("--hogs", type=int, default=0, help="busy loops kept running meanwhile (load)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--save", type=Path, help="write each run's scenario and result JSON into this folder")
    args = ap.parse_args()
    n, m = (int(x) for x in args.size.split("x"))
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.hogs)]
    try:
        rows = runs(n, m, args)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    ttc = [r["time_to_converge_s"] for r in rows if r["time_to_converge_s"] is not None]
    summary = {
        "size": args.size,
        "hogs": args.hogs,
        "runs": len(rows),
        "ok": sum(r["ok"] for r in rows),
        "departures": sum(r["departures"] for r in rows),
        "median_time_to_converge_s": statistics.median(ttc) if ttc else None,
        "rows": rows,
    }
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(
            f"{summary['ok']} of {summary['runs']} ok, {summary['departures']} departures in all; "
            f"median time to converge {summary['median_time_to_converge_s']} s"
        )
    return 0 if summary["ok"] == summary["runs"] else 1


def runs(n: int, m: int, args: argparse.Namespace) -> list[dict]:
    rows = []
    for k in range(args.runs):
        row = one(n, m, FAMILIES[k % len(FAMILIES)], 1 + k, args.timeout, args.save)
        rows.append(row)
        if not args.json:
            print(
                f"{args.size} {row['family']:9} seed {row['seed']:2}: exit {row['exit']}, checked {row['checked']}, "
                f"departures {row['departures']}, converged in {row['time_to_converge_s']} s, start-up "
                f"{row['startup_s']} s, longest beat gap {row['beat_gap_max_ms']} ms, agents' memory "
                f"{row['agents_hwm_total_mb']} MB",
                flush=True,
            )
    return rows


if __name__ == "__main__":
    sys.exit(main())
