"""Benchmark the allocation engine: CBBA in-process timings and optimality ratios against `exact`.

Run by hand (figures go in the release notes, never timed assertions in the tests):

    python benchmarks/bench_engine.py             # everything
    python benchmarks/bench_engine.py --quick     # smaller repetitions, skips 100 x 1000
    python benchmarks/bench_engine.py --json      # machine-readable

Timings: CBBA (H1) with full connectivity on seeded `uniform` scenarios (budgeted) and on two
unbudgeted kinds, `loose` (unlimited energy and capacity, open paths) and `open3-8` (`loose` with
capacities 3-8). Each scenario runs `--repeat` times and keeps its fastest run (the machine is
shared); the figures are the median and minimum over seeds of wall and process CPU time, after
one warm-up run. Optimality: mean and minimum of score / exact score over 50 seeded 3-agent x
9-task scenarios per family (scenarios whose optimum is <= 0 are skipped).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import Problem
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.sim.simulator import SimConfig, simulate
from aicbba_daemon.solve import solve

#: (kind, agents, tasks, seeds)
SIZES = [
    ("uniform", 10, 50, 20),
    ("uniform", 10, 100, 20),
    ("loose", 10, 100, 20),
    ("open3-8", 10, 100, 20),
    ("uniform", 100, 1000, 3),
    ("open3-8", 100, 1000, 3),
]
TARGETS_MS = {(10, 50): 20, (10, 100): 60, (100, 1000): 3_000}


def scenario(kind: str, n: int, m: int, seed: int) -> Problem:
    """A seeded problem of a generator family, or ``open3-8``: ``loose`` with capacities 3-8."""
    if kind != "open3-8":
        return generate(kind, n, m, seed).problem
    doc = generate("loose", n, m, seed).to_json()
    for a, cap in zip(doc["agents"], np.random.default_rng([seed, 7]).integers(3, 9, size=n)):
        a["capacity"] = int(cap)
    return scenario_from_dict(doc).problem


def time_cbba(kind: str, n: int, m: int, seeds: int, repeat: int = 3, heuristic: str = "H1") -> dict:
    """Median / min over seeds of the fastest of ``repeat`` runs of CBBA (wall and CPU ms)."""
    wall, cpu, rounds = [], [], []
    simulate(scenario(kind, 3, 6, 0), heuristic, SimConfig())  # warm-up: first-call imports
    for seed in range(seeds):
        problem = scenario(kind, n, m, seed)
        runs = []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            out = simulate(problem, heuristic, SimConfig())
            runs.append((time.perf_counter() - t0, time.process_time() - c0))
            assert out.converged and out.conflicts == 0
        wall.append(min(r[0] for r in runs) * 1000)
        cpu.append(min(r[1] for r in runs) * 1000)
        rounds.append(out.rounds)
    return {
        "kind": kind,
        "agents": n,
        "tasks": m,
        "runs": seeds,
        "repeat": repeat,
        "median_ms": statistics.median(wall),
        "min_ms": min(wall),
        "max_ms": max(wall),
        "median_cpu_ms": statistics.median(cpu),
        "min_cpu_ms": min(cpu),
        "median_rounds": statistics.median(rounds),
        "target_ms": TARGETS_MS.get((n, m)),
    }


def optimality(seeds: int = 50, algorithms=("cbba", "icba", "prim", "greedy")) -> dict:
    """Per family and algorithm: mean and min of score / exact over seeded 3 x 9 scenarios."""
    table: dict = {}
    for family in FAMILIES:
        ratios: dict = {a: [] for a in algorithms}
        for seed in range(seeds):
            scn = generate(family, 3, 9, seed)
            best = solve(scn, "exact").score
            if best <= 1e-9:
                continue
            for a in algorithms:
                ratios[a].append(solve(scn, a, "H1").score / best)
        table[family] = {a: {"mean": statistics.fmean(r), "min": min(r), "n": len(r)} for a, r in ratios.items() if r}
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds, no 100 x 1000")
    ap.add_argument("--repeat", type=int, default=3, help="runs per scenario, the fastest kept")
    ap.add_argument("--only", default="", help="comma-separated kinds to time (default: all)")
    ap.add_argument("--no-optimality", action="store_true", help="timings only")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args()
    sizes = [(k, n, m, 5) for k, n, m, _ in SIZES if n <= 10] if args.quick else SIZES
    sizes = [s for s in sizes if not args.only or s[0] in args.only.split(",")]
    report = {
        "cbba_timing": [time_cbba(k, n, m, r, args.repeat) for k, n, m, r in sizes],
        "optimality_3x9": {} if args.no_optimality else optimality(10 if args.quick else 50),
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    for row in report["cbba_timing"]:
        print(
            f"CBBA {row['kind']:<8} {row['agents']:>3} x {row['tasks']:<4}: median {row['median_ms']:8.1f} ms "
            f"(min {row['min_ms']:.1f}, max {row['max_ms']:.1f}; CPU median {row['median_cpu_ms']:.1f}, "
            f"min {row['min_cpu_ms']:.1f}; {row['runs']} seeds, best of {row['repeat']}, "
            f"{row['median_rounds']} rounds; target <= {row['target_ms']} ms)"
        )
    print("optimality (score / exact) over 3 x 9 scenarios, mean (min):")
    for family, algs in report["optimality_3x9"].items():
        cells = "  ".join(f"{a} {v['mean']:.3f} ({v['min']:.3f})" for a, v in algs.items())
        print(f"  {family:<10} n={next(iter(algs.values()))['n']:<3} {cells}")


if __name__ == "__main__":
    main()
