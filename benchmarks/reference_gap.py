"""How close CBBA comes to the centralised reference (PyVRP), with and without the improvement phase.

For held-out seeds (never used for training or tests) of every family and size, prints each
algorithm's score as a fraction of ``solve -a pyvrp``'s (median and minimum over the seeds), and
the improvement phase's time against the CBBA solve before it. Needs the ``pyvrp`` extra.

    python benchmarks/reference_gap.py --sizes 10x50,10x100 --seeds 10 --time-limit 2

A fraction above 1 means the algorithm beat PyVRP's time-limited search on that scenario.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.catalog import FAMILIES  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.solve import solve  # noqa: E402

#: Seeds far from those of tests, benchmarks and the selector's training data.
HELD_OUT = 70_000
COLUMNS = ("cbba H1", "ai-cbba", "ai-cbba+improve", "cbba H1+improve")


def fraction(score: float, ref: float) -> float:
    return score / ref if ref > 0 else float(score >= ref - 1e-9)


def one(family: str, n: int, m: int, seed: int, time_limit: float) -> dict[str, float]:
    scn = generate(family, n, m, seed=HELD_OUT + seed)
    ref = solve(scn, "pyvrp", time_limit=time_limit).score
    h1 = solve(scn, "cbba", "H1", improve=True)
    ai = solve(scn, "ai-cbba", "auto", improve=True)
    for res in (h1, ai):
        assert res.feasible and res.conflicts == 0, (family, seed)
    phase = ai.metrics["improve"]
    return {
        "cbba H1": fraction(h1.metrics["improve"]["score_before"], ref),
        "ai-cbba": fraction(phase["score_before"], ref),
        "ai-cbba+improve": fraction(ai.score, ref),
        "cbba H1+improve": fraction(h1.score, ref),
        "phase_s": phase["wall_s"],
        "solve_s": ai.metrics["wall_s"] - phase["wall_s"],
        "rounds": phase["rounds"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10x50,10x100", help="NxM,NxM,...")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=2.0, help="PyVRP's search time per scenario (s)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"{'size':>7} {'family':9} " + " ".join(f"{c:>17}" for c in COLUMNS) + "  phase/solve  rounds")
    every: dict[str, list[float]] = {c: [] for c in COLUMNS}
    for size in args.sizes.split(","):
        n, m = (int(x) for x in size.split("x"))
        for family in args.families.split(","):
            rows = [one(family, n, m, s, args.time_limit) for s in range(args.seeds)]
            cells = []
            for c in COLUMNS:
                vals = [r[c] for r in rows]
                every[c] += vals
                cells.append(f"{statistics.median(vals):.3f} (min {min(vals):.3f})")
            ratio = statistics.median(r["phase_s"] / r["solve_s"] for r in rows)
            rounds = statistics.median(r["rounds"] for r in rows)
            print(f"{size:>7} {family:9} " + " ".join(f"{c:>17}" for c in cells) + f"  {ratio:11.2f}  {rounds:6.0f}")
    cells = [f"{statistics.median(v):.3f} (min {min(v):.3f})" for v in every.values()]
    print(f"{'all':>7} {'':9} " + " ".join(f"{c:>17}" for c in cells))
    took = time.perf_counter() - t0
    print(f"({args.seeds} held-out seeds from {HELD_OUT}; PyVRP {args.time_limit} s each; {took:.0f} s)")


if __name__ == "__main__":
    main()
