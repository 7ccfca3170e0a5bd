"""How close CBBA comes to the centralised reference (PyVRP), with and without the improvement phase.

For held-out seeds (never used for training or tests) of every family and size, prints each
algorithm's score as a fraction of ``solve -a pyvrp``'s (median and minimum over the seeds), and
the improvement phase's time against the CBBA solve before it. Needs the ``pyvrp`` extra.

    python benchmarks/reference_gap.py --sizes 10x50,10x100,30x300 --seeds 5 --time-limit 2
    python benchmarks/reference_gap.py --sizes 100x1000 --seeds 2 --no-reference   # the cost only
    python benchmarks/reference_gap.py --exact --seeds 20   # against the optimum, small scenarios

A fraction above 1 means the algorithm beat PyVRP's time-limited search on that scenario.
``--cache FILE`` keeps PyVRP's scores (by family, size, seed and time limit) between runs, so a
re-run after a change to the phase costs only the CBBA solves and the phase.
"""

from __future__ import annotations

import argparse
import json
import math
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
    if math.isnan(ref):  # no reference
        return ref
    return score / ref if ref > 0 else float(score >= ref - 1e-9)


class Reference:
    """The reference's scores, computed once per scenario (and kept in ``path`` when given)."""

    def __init__(self, path: Path | None, algorithm: str, time_limit: float) -> None:
        self.path, self.algorithm, self.time_limit = path, algorithm, time_limit
        self.scores: dict[str, float] = json.loads(path.read_text()) if path and path.exists() else {}

    def score(self, scn: object, key: str) -> float:
        key = f"{self.algorithm}/{self.time_limit:g}/{key}"
        if key not in self.scores:
            limit = {"time_limit": self.time_limit} if self.algorithm == "pyvrp" else {}
            self.scores[key] = solve(scn, self.algorithm, **limit).score  # type: ignore[arg-type]
            if self.path:
                self.path.write_text(json.dumps(self.scores, indent=0, sort_keys=True))
        return self.scores[key]


def one(family: str, n: int, m: int, seed: int, ref: Reference | None) -> dict[str, float]:
    scn = generate(family, n, m, seed=seed)
    best = ref.score(scn, f"{family}/{n}x{m}/{seed}") if ref else float("nan")
    h1 = solve(scn, "cbba", "H1", improve=True)
    ai = solve(scn, "ai-cbba", "auto", improve=True)
    for res in (h1, ai):
        assert res.feasible and res.conflicts == 0, (family, seed)
    phase = ai.metrics["improve"]
    return {
        "cbba H1": fraction(h1.metrics["improve"]["score_before"], best),
        "ai-cbba": fraction(phase["score_before"], best),
        "ai-cbba+improve": fraction(ai.score, best),
        "cbba H1+improve": fraction(h1.score, best),
        "phase_s": phase["wall_s"],
        "solve_s": ai.metrics["wall_s"] - phase["wall_s"],
        "rounds": phase["rounds"],
        "seed": seed,
    }


def cell(vals: list[float]) -> str:
    return f"{statistics.median(vals):.3f} (min {min(vals):.3f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10x50,10x100", help="NxM,NxM,...")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=HELD_OUT, help="the first held-out seed")
    ap.add_argument("--time-limit", type=float, default=2.0, help="PyVRP's search time per scenario (s)")
    ap.add_argument("--cache", type=Path, help="a JSON file keeping the reference's scores between runs")
    ap.add_argument("--no-reference", action="store_true", help="only the phase's time against the solve")
    ap.add_argument("--exact", action="store_true", help="against exact, on 2-3 agents x 6-10 tasks")
    args = ap.parse_args()
    t0 = time.perf_counter()
    ref = None if args.no_reference else Reference(args.cache, "exact" if args.exact else "pyvrp", args.time_limit)
    sizes = ["small"] if args.exact else args.sizes.split(",")
    print(f"{'size':>7} {'family':9} " + " ".join(f"{c:>17}" for c in COLUMNS) + "  phase/solve (max)  rounds  worst")
    every: dict[str, list[float]] = {c: [] for c in COLUMNS}
    ratios: list[float] = []
    for size in sizes:
        n, m = (0, 0) if args.exact else (int(x) for x in size.split("x"))
        per_size: dict[str, list[float]] = {c: [] for c in COLUMNS}
        for family in args.families.split(","):
            seeds = range(args.first_seed, args.first_seed + args.seeds)
            if args.exact:  # 2-3 agents, 6-10 tasks, drawn by the seed
                rows = [one(family, 2 + s % 2, 6 + s % 5, s, ref) for s in seeds]
            else:
                rows = [one(family, n, m, s, ref) for s in seeds]
            for c in COLUMNS:
                vals = [r[c] for r in rows]
                every[c] += vals
                per_size[c] += vals
            ratio = [r["phase_s"] / r["solve_s"] for r in rows]
            ratios += ratio
            rounds = statistics.median(r["rounds"] for r in rows)
            worst = int(min(rows, key=lambda r: r["ai-cbba+improve"])["seed"])
            cells = " ".join(f"{cell([r[c] for r in rows]):>17}" for c in COLUMNS)
            cost = f"{statistics.median(ratio):6.2f} ({max(ratio):5.2f})"
            print(f"{size:>7} {family:9} {cells}  {cost}  {rounds:6.0f}  {worst}")
        print(f"{size:>7} {'all':9} " + " ".join(f"{cell(v):>17}" for v in per_size.values()))
    print(f"{'all':>7} {'':9} " + " ".join(f"{cell(v):>17}" for v in every.values()))
    print(f"phase/solve: median {statistics.median(ratios):.2f}, max {max(ratios):.2f}")
    took = time.perf_counter() - t0
    what = "exact" if args.exact else f"PyVRP {args.time_limit} s each"
    print(f"({args.seeds} held-out seeds from {args.first_seed}; {what}; {took:.0f} s)")


if __name__ == "__main__":
    main()
