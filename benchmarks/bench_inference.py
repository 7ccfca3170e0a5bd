"""Inference time of the heuristic selector on a 10-agent, 60-task mission (numpy only).

Run: ``python benchmarks/bench_inference.py [--runs 2000]``. Prints the median and 95th percentile
of (a) building the mission graph, (b) the GCN forward pass, (c) the whole ``select_heuristic``,
on a scenario whose problem arrays (distance matrices, shared by every algorithm) already exist.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Callable

import numpy as np

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.learned import select_heuristic, shipped_weights
from aicbba_daemon.learned.features import mission_graph
from aicbba_daemon.learned.gcn import predict_graph


def _time(fn: Callable[[], object], runs: int) -> np.ndarray:
    for _ in range(min(50, runs)):
        fn()
    out = np.empty(runs)
    for k in range(runs):
        t = time.perf_counter()
        fn()
        out[k] = time.perf_counter() - t
    return out * 1e3


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    w = shipped_weights()
    figures: dict[str, float] = {}
    for family in FAMILIES:
        scn = generate(family, 10, 60, seed=0)
        _ = scn.problem
        graph = mission_graph(scn)
        for label, fn in (("graph", lambda: mission_graph(scn)), ("forward", lambda: predict_graph(w, graph)),
                          ("select", lambda: select_heuristic(scn, w))):
            t = _time(fn, args.runs)
            figures[f"{family}.{label}.median_ms"] = float(np.median(t))
            figures[f"{family}.{label}.p95_ms"] = float(np.percentile(t, 95))
    worst = max(v for k, v in figures.items() if k.endswith("select.median_ms"))
    figures["worst_family_select_median_ms"] = worst
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for k, v in figures.items():
            print(f"{k:42s} {v:8.4f}")
        print(f"10 agents x 60 tasks, select_heuristic median (worst family): {worst:.3f} ms "
              f"({'within' if worst <= 1.0 else 'OVER'} the 1 ms target)")
    assert "torch" not in sys.modules
    return figures


if __name__ == "__main__":
    main()
