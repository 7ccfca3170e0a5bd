"""What the improvement phase costs in-process: its CPU time over the AI-CBBA solve before it.

For seeds of every family at each size, times ``solve(scn, "ai-cbba")`` (plain, no phase) and
then :func:`~aicbba_daemon.algorithms.improve.improve_paths` on its agreed allocation, both in
process CPU time (steadier than wall time on a shared machine), and prints per family the median
over seeds of phase / solve, the rounds, and the phase's score (so a change to the phase that
should make the same rounds can be checked to give the same scores):

    python benchmarks/phase_cost.py --sizes 10x100 --seeds 3
    python benchmarks/phase_cost.py --sizes 100x1000 --seeds 1 --json

``--repeat R`` keeps the fastest of R runs of each (small sizes: a 10 ms solve timed once is
noise).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.algorithms.improve import improve_paths  # noqa: E402
from aicbba_daemon.core.catalog import FAMILIES  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.core.scoring import paths_from_assignment  # noqa: E402
from aicbba_daemon.solve import solve  # noqa: E402

HELD_OUT = 70_000


def one(family: str, n: int, m: int, seed: int, repeat: int) -> dict[str, float]:
    scn = generate(family, n, m, seed=seed)
    solve_s, phase_s = [], []
    for _ in range(repeat):
        t0 = time.process_time()
        res = solve(scn, "ai-cbba", "auto")
        solve_s.append(time.process_time() - t0)
        paths = paths_from_assignment(scn, res.assignment)
        t0 = time.process_time()
        phase = improve_paths(scn.problem, paths)
        phase_s.append(time.process_time() - t0)
    return {
        "seed": seed,
        "solve_s": min(solve_s),
        "phase_s": min(phase_s),
        "ratio": min(phase_s) / min(solve_s),
        "rounds": phase.rounds,
        "before": phase.score_before,
        "after": phase.score_after,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10x100", help="NxM,NxM,...")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=HELD_OUT)
    ap.add_argument("--repeat", type=int, default=1, help="keep the fastest of this many runs of each")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args()
    out: dict[str, dict[str, list[dict[str, float]]]] = {}
    for size in args.sizes.split(","):
        n, m = (int(x) for x in size.split("x"))
        out[size] = {}
        medians = []
        if not args.json:
            head = f"{'size':>8} {'family':9} {'phase/solve':>11} {'(max)':>7} {'solve s':>8} {'phase s':>8}"
            print(head + " rounds  score")
        for family in args.families.split(","):
            rows = [one(family, n, m, s, args.repeat) for s in range(args.first_seed, args.first_seed + args.seeds)]
            out[size][family] = rows
            ratio = statistics.median(r["ratio"] for r in rows)
            medians.append(ratio)
            if not args.json:
                print(
                    f"{size:>8} {family:9} {ratio:11.2f} ({max(r['ratio'] for r in rows):5.2f})"
                    f" {statistics.median(r['solve_s'] for r in rows):8.3f}"
                    f" {statistics.median(r['phase_s'] for r in rows):8.3f}"
                    f" {statistics.median(r['rounds'] for r in rows):6.0f}  "
                    + " ".join(f"{r['after']:.3f}" for r in rows)
                )
        if not args.json:
            print(f"{size:>8} {'median':9} {statistics.median(medians):11.2f}")
    if args.json:
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
