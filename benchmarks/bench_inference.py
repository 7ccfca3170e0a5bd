"""Inference time of the heuristic selector on a 10-agent, 60-task mission (numpy only).

Run: ``python benchmarks/bench_inference.py [--runs 200]``. Prints the median and 95th percentile
of (a) the four SGA rollouts (graph features since feature version 2), (b) the mission graph
without them, (c) the whole mission graph, (d) the GCN forward pass, (e) the whole
``select_heuristic``, on a scenario whose problem arrays (distance matrices, shared by every
algorithm) already exist.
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
from aicbba_daemon.learned.features import mission_graph, rollout_scores
from aicbba_daemon.learned.gcn import predict_graph


def _time(fn: Callable[[], object], runs: int) -> np.ndarray:
    for _ in range(min(10, runs)):
        fn()
    out = np.empty(runs)
    for k in range(runs):
        t = time.perf_counter()
        fn()
        out[k] = time.perf_counter() - t
    return out * 1e3


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    w = shipped_weights()
    figures: dict[str, float] = {}
    for family in FAMILIES:
        scn = generate(family, 10, 60, seed=0)
        _ = scn.problem
        graph = mission_graph(scn)
        for label, fn in (("rollouts", lambda: rollout_scores(scn)),
                          ("graph_without_rollouts", lambda: mission_graph(scn, rollouts=False)),
                          ("graph", lambda: mission_graph(scn)),
                          ("forward", lambda: predict_graph(w, graph)), ("select", lambda: select_heuristic(scn, w))):
            t = _time(fn, args.runs)
            figures[f"{family}.{label}.median_ms"] = float(np.median(t))
            figures[f"{family}.{label}.p95_ms"] = float(np.percentile(t, 95))
    worst = max(v for k, v in figures.items() if k.endswith("select.median_ms"))
    figures["worst_family_select_median_ms"] = worst
    no_rollouts = max(figures[f"{f}.graph_without_rollouts.median_ms"] + figures[f"{f}.forward.median_ms"]
                      for f in FAMILIES)
    figures["worst_family_graph_without_rollouts_plus_forward_median_ms"] = no_rollouts
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for k, v in figures.items():
            print(f"{k:50s} {v:8.4f}")
        print(f"10 agents x 60 tasks, select_heuristic median (worst family): {worst:.3f} ms "
              f"({'within' if worst <= 1.0 else 'OVER'} the 1 ms target); the GCN alone (graph "
              f"without the SGA rollouts + forward) {no_rollouts:.3f} ms")
    assert "torch" not in sys.modules
    return figures


if __name__ == "__main__":
    main()
