"""Seeded results of ``solve`` over many families, algorithms, heuristics and network settings.

Prints (or writes with ``--out``) one JSON document: per case the assignment, score, rounds,
messages, bytes, drops, convergence and verdict (timings left out). Two trees that give the
same document make the same decisions; ``python benchmarks/seeded_results.py --out a.json``
before a refactor and again after, then ``cmp``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.sim.events import Departure  # noqa: E402
from aicbba_daemon.sim.simulator import SimConfig  # noqa: E402
from aicbba_daemon.solve import solve  # noqa: E402

FAMILIES = ("uniform", "clustered", "depot", "tight", "loose", "hetero")
SIZES = ((3, 8), (5, 14), (7, 24))
NETWORKS: dict[str, dict[str, Any]] = {
    "clean": {},
    "ring": {"topology": "ring"},
    "line-drop": {"topology": "line", "drop": 0.3, "seed": 5},
    "delay": {"delay": 2, "seed": 3},
    "star-dup": {"topology": "star", "duplicate": 0.4, "delay": 1, "seed": 7},
    "geo": {"topology": "geometric:30"},
    "links": {"topology": "ring", "link_delay": 3, "skip_agreeing": True, "seed": 2},
    "departure": {"departures": (Departure(1, 3, release=1, spread=2),), "seed": 4},
    "rejoin": {"topology": "ring", "departures": (Departure(0, 4, spread=2, rejoin=14),), "skip_agreeing": True},
    "capped": {"max_rounds": 3},
}
DROPPED = ("wall_s", "time_to_converge_s")


def figures(res: Any) -> dict[str, Any]:
    """The decisions of one result, without timings."""
    doc = res if isinstance(res, dict) else res.to_json()
    metrics = {k: v for k, v in doc.get("metrics", {}).items() if k not in DROPPED}
    keep = ("assignment", "score", "converged", "conflicts", "feasible", "heuristic", "verdict", "components")
    return {**{k: doc[k] for k in keep if k in doc}, "metrics": metrics, "scores": doc.get("scores")}


def run() -> dict[str, Any]:
    """Every case, keyed by family/size/seed/algorithm/heuristic/network."""
    out: dict[str, Any] = {}
    for family in FAMILIES:
        for n, m in SIZES:
            for seed in (0, 1):
                scn = generate(family, n, m, seed)
                base = f"{family}/{n}x{m}/s{seed}"
                for h in ("H1", "H2", "H3", "H4"):
                    for name, net in NETWORKS.items():
                        out[f"{base}/cbba/{h}/{name}"] = figures(solve(scn, "cbba", h, network=SimConfig(**net)))
                for alg, h in (("icba", "H1"), ("icba", "H3"), ("greedy", "H2"), ("prim", "H1"), ("oracle", "H1")):
                    for name in ("clean", "line-drop"):
                        out[f"{base}/{alg}/{h}/{name}"] = figures(
                            solve(scn, alg, h, network=SimConfig(**NETWORKS[name]))
                        )
                if seed == 0:
                    out[f"{base}/ai-cbba/auto/clean"] = figures(solve(scn, "ai-cbba", "auto"))
                    if n * m <= 40:
                        out[f"{base}/exact/H1/clean"] = figures(solve(scn, "exact", "H1"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write the JSON here (default: print it)")
    args = ap.parse_args()
    doc = run()
    text = json.dumps(doc, indent=1, sort_keys=True)
    if args.out:
        args.out.write_text(text + "\n")
        print(f"{len(doc)} cases written to {args.out}")
    else:
        print(text)


if __name__ == "__main__":
    main()
