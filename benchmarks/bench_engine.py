"""Benchmark the allocation engine: CBBA in-process timings and optimality ratios against `exact`.

Run by hand (figures go in the release notes, never timed assertions in the tests):

    python benchmarks/bench_engine.py             # everything
    python benchmarks/bench_engine.py --quick     # smaller repetitions, skips 100 x 1000
    python benchmarks/bench_engine.py --json      # machine-readable

Timings: CBBA (H1) on `uniform` scenarios with full connectivity, median wall time of `simulate`
over seeded scenarios. Optimality: mean and minimum of score / exact score over 50 seeded
3-agent x 9-task scenarios per family (scenarios whose optimum is <= 0 are skipped).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from aicbba_daemon.algorithms.solve import solve
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.sim.simulator import SimConfig, simulate

SIZES = [(10, 50, 20), (10, 100, 20), (100, 1000, 3)]
TARGETS_MS = {(10, 50): 20, (10, 100): 60, (100, 1000): 10_000}


def time_cbba(n: int, m: int, reps: int, heuristic: str = "H1") -> dict:
    """Median / min / max wall time of CBBA on `reps` seeded uniform scenarios of size n x m."""
    times, rounds = [], []
    for seed in range(reps):
        problem = generate("uniform", n, m, seed).problem
        t0 = time.perf_counter()
        out = simulate(problem, heuristic, SimConfig())
        times.append(time.perf_counter() - t0)
        rounds.append(out.rounds)
        assert out.converged and out.conflicts == 0
    ms = [t * 1000 for t in times]
    return {"agents": n, "tasks": m, "runs": reps, "median_ms": statistics.median(ms), "min_ms": min(ms),
            "max_ms": max(ms), "median_rounds": statistics.median(rounds), "target_ms": TARGETS_MS.get((n, m))}


def optimality(seeds: int = 50, algorithms=("cbba", "icba", "prim", "greedy")) -> dict:
    """Per family and algorithm: mean and min of score / exact over seeded 3 x 9 scenarios."""
    table: dict = {}
    for family in FAMILIES:
        ratios: dict = {a: [] for a in algorithms}
        for seed in range(seeds):
            scn = generate(family, 3, 9, seed)
            best = solve(scn, "exact")["score"]
            if best <= 1e-9:
                continue
            for a in algorithms:
                ratios[a].append(solve(scn, a, "H1")["score"] / best)
        table[family] = {a: {"mean": statistics.fmean(r), "min": min(r), "n": len(r)} for a, r in ratios.items() if r}
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no 100 x 1000")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args()
    sizes = [(n, m, 5) for n, m, _ in SIZES[:2]] if args.quick else SIZES
    report = {"cbba_timing": [time_cbba(n, m, r) for n, m, r in sizes],
              "optimality_3x9": optimality(10 if args.quick else 50)}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    for row in report["cbba_timing"]:
        print(f"CBBA {row['agents']:>3} x {row['tasks']:<4}: median {row['median_ms']:8.1f} ms "
              f"(min {row['min_ms']:.1f}, max {row['max_ms']:.1f}, {row['runs']} runs, "
              f"{row['median_rounds']} rounds; target <= {row['target_ms']} ms)")
    print("optimality (score / exact) over 3 x 9 scenarios, mean (min):")
    for family, algs in report["optimality_3x9"].items():
        cells = "  ".join(f"{a} {v['mean']:.3f} ({v['min']:.3f})" for a, v in algs.items())
        print(f"  {family:<10} n={next(iter(algs.values()))['n']:<3} {cells}")


if __name__ == "__main__":
    main()
