"""How well can any selector pick the oracle's heuristic? A ceiling from near-identical missions.

Draws scenarios from the training distribution (``learned.dataset.specs``, a seed the shipped
data did not use), makes ``--copies`` copies of each with every task moved by a normal jitter of
``--jitter`` times the mission's side and every reward scaled by ``1 + N(0, jitter)``, and runs
CBBA with H1..H4 on every copy. For each scenario, ``p_h`` is the share of copies where heuristic
``h`` reaches the best score (ties count). A selector that gives one answer for missions this
close cannot pick the oracle's heuristic on more than ``max_h p_h`` of the copies: the mean of that
is the ceiling printed. Also printed: how often the unperturbed winner stays a winner, and how
often the shipped selector picks a winner on the same copies.

Run: ``python benchmarks/selection_ceiling.py [--count 120] [--copies 8] [--jitter 0.01] [-j 0]``.
The defaults (120 scenarios x 9 missions each) took about 3 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.learned import HEURISTICS, select_heuristic
from aicbba_daemon.learned.dataset import build_scenario, specs, ties
from aicbba_daemon.learned.parallel import imap
from aicbba_daemon.solve import solve


def _copy(doc: dict[str, Any], jitter: float, rng: np.random.Generator) -> dict[str, Any]:
    pos = np.array([t["position"] for t in doc["tasks"]], float)
    side = float(np.ptp(pos, axis=0).max()) if len(pos) > 1 else 1.0
    out = json.loads(json.dumps(doc))
    for t in out["tasks"]:
        t["position"] = [float(c + rng.normal() * jitter * side) for c in t["position"]]
        t["reward"] = float(t["reward"] * max(1.0 + rng.normal() * jitter, 0.0))
    return out


def _scores(doc: dict[str, Any]) -> tuple[np.ndarray, str]:
    scn = scenario_from_dict(doc)
    return np.array([solve(scn, "cbba", h).score for h in HEURISTICS]), select_heuristic(scn)[0]


def _one(job: tuple[dict[str, Any], int, float]) -> dict[str, Any]:
    spec, copies, jitter = job
    doc = build_scenario(spec).to_json()
    base, _ = _scores(doc)
    rng = np.random.default_rng(spec["tweak_seed"] + 1)
    wins, picked = [], []
    for _ in range(copies):
        sc, choice = _scores(_copy(doc, jitter, rng))
        best = ties(sc[None])[0]
        wins.append(best)
        picked.append(bool(best[HEURISTICS.index(choice)]))
    w = np.array(wins)
    return {
        "p": w.mean(axis=0).tolist(),
        "base_stays": float(w[:, int(np.argmax(base))].mean()),
        "selector": float(np.mean(picked)),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=120, help="scenarios")
    ap.add_argument("--copies", type=int, default=8, help="perturbed copies per scenario")
    ap.add_argument("--jitter", type=float, default=0.01, help="relative size of the perturbation")
    ap.add_argument("--seed", type=int, default=4242, help="spec seed (the shipped data used 0)")
    ap.add_argument("-j", "--workers", type=int, default=0, help="processes (0 = all cores)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    jobs = [(s, args.copies, args.jitter) for s in specs(args.count, args.seed)]
    rows = list(imap(_one, jobs, args.workers or None, chunksize=1))
    p = np.array([r["p"] for r in rows])
    out = {
        "count": args.count,
        "copies": args.copies,
        "jitter": args.jitter,
        "seed": args.seed,
        "ceiling": float(p.max(axis=1).mean()),
        "base_winner_stays": float(np.mean([r["base_stays"] for r in rows])),
        "shipped_selector": float(np.mean([r["selector"] for r in rows])),
        "win_rate": {h: float(p[:, k].mean()) for k, h in enumerate(HEURISTICS)},
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{args.count} scenarios x {args.copies} copies, jitter {args.jitter:g}:")
        print(f"  ceiling of any selector (mean max_h p_h)   {out['ceiling']:.3f}")
        print(f"  unperturbed winner stays a winner          {out['base_winner_stays']:.3f}")
        print(f"  shipped selector picks a winner            {out['shipped_selector']:.3f}")
    return out


if __name__ == "__main__":
    main()
