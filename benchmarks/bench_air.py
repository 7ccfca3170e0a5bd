"""What a swarm puts on the air: bytes and messages per kind, converging and idle (docs/protocol.md).

    python benchmarks/bench_air.py                      # 10x50, 30x150, 50x200; 10 s idle each
    python benchmarks/bench_air.py --sizes 10x50 --idle 5
    python benchmarks/bench_air.py --drop 0.3 --latency-ms 50 --runs 20 --sizes 10x50,30x150
    python benchmarks/bench_air.py --json

Each case starts a real swarm over Zenoh on loopback (the agents ``swarm run`` spawns: the same
daemon as a hand-started ``aicbba agent``), and a subscriber on the orchestrator's session counts
every sample under the swarm's prefix, by kind (``bid``, ``beat``, ``status``, ``ask``, ...):

- *converging*: from the mission's publication to the published result;
- *idle*: the ``--idle`` seconds from ``--idle-after`` seconds after it (default 1 s: the result's
  own tail, the assignment and the plans that turn agreed, is not idle traffic), agents still
  running; reported per agent and second.

Every result is checked independently (``experiments.campaign_check``: recomputed from the
scenario, conflict-free, every agent live and agreed); a run that fails its check or does not
converge is counted and shown. Time to converge is the result's ``time_to_converge_s`` (median).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import threading
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.orchestrator import Swarm  # noqa: E402
from aicbba_daemon.experiments.campaign_check import Expected, check_result  # noqa: E402


class Counting:
    """Samples and payload bytes per kind (the key's third chunk), between :meth:`mark` calls."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.msgs: Counter[str] = Counter()
        self.bytes: Counter[str] = Counter()

    def __call__(self, key: str, payload: bytes) -> None:
        kind = str(key).split("/")[2] if str(key).count("/") >= 2 else "?"
        with self.lock:
            self.msgs[kind] += 1
            self.bytes[kind] += len(payload)

    def mark(self) -> tuple[Counter[str], Counter[str]]:
        """What was counted since the last mark."""
        with self.lock:
            out = (self.msgs, self.bytes)
            self.msgs, self.bytes = Counter(), Counter()
        return out


def run_case(n: int, m: int, args: argparse.Namespace) -> dict:
    """``args.runs`` missions of seeds 0.. on one swarm of ``n`` processes; traffic and checks."""
    rows, failures = [], []
    scn0 = generate(args.family, n, m, seed=0)
    opts = SwarmOptions(
        heuristic="H2", drop=args.drop, latency_ms=args.latency_ms, timeout_s=args.timeout, progress=False
    )
    with Swarm(scn0.agent_ids, opts) as sw:
        count = Counting()
        assert sw.transport is not None
        sw.transport.subscribe(f"{sw.keys.prefix}/**", count)
        for seed in range(args.runs):
            scn = generate(args.family, n, m, seed=seed)
            count.mark()
            result, code = sw.run(scn, opts)
            conv_m, conv_b = count.mark()
            problems = check_result(scn.to_json(), result, Expected(0, live=tuple(scn.agent_ids)))
            if code != 0 or problems:
                failures.append({"seed": seed, "exit": code, "problems": problems[:3]})
            idle_m: Counter[str] = Counter()
            idle_b: Counter[str] = Counter()
            if args.idle > 0 and seed == 0:
                time.sleep(args.idle_after)  # the result's own tail (the assignment, last plans) first
                tail_m, tail_b = count.mark()
                conv_m.update(tail_m)  # counted with the converging traffic
                conv_b.update(tail_b)
                time.sleep(args.idle)
                idle_m, idle_b = count.mark()
            rows.append(
                {
                    "seed": seed,
                    "exit": code,
                    "time_to_converge_s": result["metrics"].get("time_to_converge_s"),
                    "converging_msgs": dict(conv_m),
                    "converging_bytes": dict(conv_b),
                    "idle_bytes_per_agent_s": {k: v / n / args.idle for k, v in idle_b.items()} if idle_b else {},
                    "idle_msgs_per_agent_s": {k: v / n / args.idle for k, v in idle_m.items()} if idle_m else {},
                }
            )
    ttc = [r["time_to_converge_s"] for r in rows if r["time_to_converge_s"] is not None]
    first = rows[0]
    return {
        "size": f"{n}x{m}",
        "runs": len(rows),
        "converged_and_checked": len(rows) - len(failures),
        "failures": failures,
        "median_time_to_converge_s": round(statistics.median(ttc), 3) if ttc else None,
        "converging_bytes": first["converging_bytes"],
        "converging_msgs": first["converging_msgs"],
        "idle_bytes_per_agent_s": {k: round(v, 1) for k, v in first["idle_bytes_per_agent_s"].items()},
        "idle_total_bytes_per_agent_s": round(sum(first["idle_bytes_per_agent_s"].values()), 1),
        "rows": rows,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10x50,30x150,50x200", help="comma list of NxM")
    ap.add_argument("--runs", type=int, default=1, help="missions per size (seeds 0..)")
    ap.add_argument("--idle", type=float, default=10.0, help="seconds of idle counted after the first mission")
    ap.add_argument(
        "--idle-after", type=float, default=1.0, help="seconds after the result before idle is counted (its tail)"
    )
    ap.add_argument("--drop", type=float, default=0.0)
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--family", default="uniform")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = []
    for size in args.sizes.split(","):
        n, m = (int(x) for x in size.split("x"))
        case = run_case(n, m, args)
        out.append(case)
        if not args.json:
            kb = {k: round(v / 1024, 1) for k, v in sorted(case["converging_bytes"].items())}
            print(
                f"{case['size']}: {case['converged_and_checked']}/{case['runs']} converged and checked, "
                f"median time to converge {case['median_time_to_converge_s']} s; converging KB {kb}, "
                f"msgs {dict(sorted(case['converging_msgs'].items()))}; idle B/s per agent "
                f"{case['idle_bytes_per_agent_s']} (total {case['idle_total_bytes_per_agent_s']})",
                flush=True,
            )
            for f in case["failures"]:
                print(f"  failed: {f}", flush=True)
    if args.json:
        print(json.dumps(out, indent=1))
    return 0 if all(c["converged_and_checked"] == c["runs"] for c in out) else 1


if __name__ == "__main__":
    sys.exit(main())
