"""Inference time of the heuristic selector on a 10-agent, 60-task mission (numpy only).

Run: ``python benchmarks/bench_inference.py [--runs 200] [--sizes]``. Prints the minimum, median
and 95th percentile (the machine is shared: the minimum is the least disturbed) of (a) the four
SGA rollouts (graph features since feature version 2), (b) the mission graph
without them, (c) the whole mission graph, (d) the GCN forward pass, (e) the whole
``select_heuristic``, on a scenario whose problem arrays (distance matrices, shared by every
algorithm) already exist. ``--sizes`` also times the rollouts against the CBBA solve they precede
(H1, in-process) at 10 x 60, 30 x 300 and 100 x 1000 (``uniform``, fastest of three runs).
The targets: the four rollouts <= 3 ms at 10 x 60 in every family and <= 10 % of the
CBBA solve at every size, the GCN alone (graph without rollouts + forward) <= 1 ms. The rollouts
run on ``algorithms.sga`` (see ``docs/learned.md``): its C kernel, or with ``--kernel numpy``
the numpy one it falls back to without a compiler; the summary lines say which kernel ran and
which targets hold.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable

import numpy as np

from aicbba_daemon.algorithms import sga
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


def _once(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1e3


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sizes", action="store_true", help="rollouts versus the CBBA solve at three sizes")
    ap.add_argument("--kernel", choices=["c", "numpy"], default="c", help="the rollouts' kernel (default c)")
    args = ap.parse_args(argv)
    if args.kernel == "numpy":
        sga.NATIVE = None
    elif sga.NATIVE is None:
        ap.error("the C kernel is not built (pip install -e . needs a C compiler); try --kernel numpy")
    w = shipped_weights()
    figures: dict[str, float] = {}
    for family in FAMILIES:
        scn = generate(family, 10, 60, seed=0)
        _ = scn.problem
        graph = mission_graph(scn)
        for label, fn in (
            ("rollouts", lambda: rollout_scores(scn)),
            ("graph_without_rollouts", lambda: mission_graph(scn, rollouts=False)),
            ("graph", lambda: mission_graph(scn)),
            ("forward", lambda: predict_graph(w, graph)),
            ("select", lambda: select_heuristic(scn, w)),
        ):
            t = _time(fn, args.runs)
            figures[f"{family}.{label}.min_ms"] = float(t.min())
            figures[f"{family}.{label}.median_ms"] = float(np.median(t))
            figures[f"{family}.{label}.p95_ms"] = float(np.percentile(t, 95))
    worst = max(v for k, v in figures.items() if k.endswith("select.median_ms"))
    figures["worst_family_select_median_ms"] = worst
    roll = max(v for k, v in figures.items() if k.endswith(".rollouts.median_ms"))
    figures["worst_family_rollouts_median_ms"] = roll
    no_rollouts = max(
        figures[f"{f}.graph_without_rollouts.median_ms"] + figures[f"{f}.forward.median_ms"] for f in FAMILIES
    )
    figures["worst_family_graph_without_rollouts_plus_forward_median_ms"] = no_rollouts
    if args.sizes:
        figures.update(rollouts_versus_solve())
    if args.json:
        print(json.dumps({"kernel": args.kernel, **figures}, indent=2))
    else:
        for k, v in figures.items():
            print(f"{k:50s} {v:8.4f}")
        print(f"rollout kernel: {args.kernel}")
        print(
            f"10 agents x 60 tasks, select_heuristic median (worst family): {worst:.3f} ms "
            f"({'within' if worst <= 3.0 else 'OVER'} the 3 ms target); the GCN alone (graph "
            f"without the SGA rollouts + forward) {no_rollouts:.3f} ms "
            f"({'within' if no_rollouts <= 1.0 else 'OVER'} the 1 ms target); the four SGA rollouts "
            f"{roll:.3f} ms ({'within' if roll <= 3.0 else 'OVER'} the 3 ms target)"
        )
        for key in (k for k in figures if k.endswith("rollouts_over_cbba")):
            share = figures[key]
            print(
                f"{key.split('.')[0]}: rollouts {100 * share:.1f} % of the CBBA solve "
                f"({'within' if share <= 0.10 else 'OVER'} the 10 % target)"
            )
    assert "torch" not in sys.modules
    return figures


def rollouts_versus_solve(sizes=((10, 60), (30, 300), (100, 1000))) -> dict[str, float]:
    """Fastest of three runs of the rollouts and of CBBA (H1) on ``uniform`` scenarios, and their ratio."""
    from aicbba_daemon.sim.simulator import simulate

    out: dict[str, float] = {}
    for n, m in sizes:
        problem_scn = generate("uniform", n, m, seed=0)
        roll = min(_once(lambda: rollout_scores(problem_scn)) for _ in range(3))
        cbba = min(_once(lambda: simulate(problem_scn.problem, "H1")) for _ in range(3))
        out[f"{n}x{m}.rollouts_ms"], out[f"{n}x{m}.cbba_ms"] = float(roll), float(cbba)
        out[f"{n}x{m}.rollouts_over_cbba"] = float(roll / cbba)
    return out


if __name__ == "__main__":
    main()
