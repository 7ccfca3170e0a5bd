"""Which bids of the improvement phase earn their cost: the phase without each kind in turn.

From AI-CBBA's agreed allocation on held-out seeds of every family, runs the phase with every bid
kind, then without each one, and prints the mean score lost against the full phase (per cent of
the full phase's gain over plain AI-CBBA) and the phase's CPU time. ``--try`` compares settings of
the phase's modules instead (each ``module.NAME=value``, against the defaults):

    python benchmarks/improve_ablation.py --size 10x50 --seeds 4
    python benchmarks/improve_ablation.py --size 10x100 --seeds 3 --try moves.CHAIN_MAX=6 --try improve.NEAR=20
"""

from __future__ import annotations

import argparse
import ast
import importlib
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.algorithms import improve  # noqa: E402
from aicbba_daemon.core.catalog import FAMILIES  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.core.scoring import paths_from_assignment  # noqa: E402
from aicbba_daemon.solve import solve  # noqa: E402

HELD_OUT = 70_000


def run(cases: list, without: str | None, setting: str | None = None) -> tuple[list[float], float]:
    full_bids, full_pairs = improve.BIDS, improve.PAIR_BIDS
    improve.BIDS = tuple(b for b in full_bids if b.__name__ != without)
    improve.PAIR_BIDS = tuple(b for b in full_pairs if b.__name__ != without)
    module, name, old = None, "", None
    if setting:
        target, value = setting.split("=", 1)
        where, name = target.rsplit(".", 1)
        module = importlib.import_module(f"aicbba_daemon.algorithms.{where}")
        old = getattr(module, name)
        setattr(module, name, ast.literal_eval(value))
    try:
        t0 = time.process_time()  # CPU time: steadier than wall time on a shared machine
        scores = [improve.improve_paths(p, paths).score_after for p, paths in cases]
        return scores, time.process_time() - t0
    finally:
        improve.BIDS, improve.PAIR_BIDS = full_bids, full_pairs
        if module is not None:
            setattr(module, name, old)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="10x50")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=HELD_OUT)
    ap.add_argument("--try", dest="tries", action="append", default=[], help="module.NAME=value (repeatable)")
    args = ap.parse_args()
    n, m = (int(x) for x in args.size.split("x"))
    cases, plain = [], []
    for family in FAMILIES:
        for k in range(args.seeds):
            scn = generate(family, n, m, seed=args.first_seed + k)
            res = solve(scn, "ai-cbba", "auto")
            cases.append((scn.problem, paths_from_assignment(scn, res.assignment)))
            plain.append(res.score)
    full, full_s = run(cases, None)
    gain = sum(f - p for f, p in zip(full, plain))
    print(f"{args.size}, {len(cases)} scenarios: the full phase gains {gain:.1f} over plain AI-CBBA in {full_s:.2f} s")
    variants = [(None, t) for t in args.tries] if args.tries else [(b.__name__, None) for b in improve.BIDS]
    for without, setting in variants:
        scores, took = run(cases, without, setting)
        lost = sum(f - s for f, s in zip(full, scores))
        worst = max((f - s) / max(abs(f), 1e-9) for f, s in zip(full, scores))
        label = f"with {setting}" if setting else f"without {without}"
        print(
            f"{label:28s}: {100 * lost / max(gain, 1e-9):6.1f} % of the gain lost "
            f"(worst scenario {100 * worst:5.2f} % of its score), time {took / full_s:.2f} x"
        )
    print(f"(median plain score {statistics.median(plain):.1f})")


if __name__ == "__main__":
    main()
