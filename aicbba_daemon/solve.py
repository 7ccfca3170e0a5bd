"""The one entry point every interface calls: ``solve(scenario, algorithm, heuristic) -> result``.

Algorithms: ``cbba`` (the simulator, one heuristic), ``ai-cbba`` (the learned selector picks the
heuristic, then CBBA), ``oracle`` (CBBA with each heuristic, keep the best score), ``icba``,
``greedy`` (SGA), ``prim`` and ``exact``. The result is the contract's document with metrics and
a ``verdict`` (``core.verdict``): exit code 0 when converged, conflict-free and feasible on one
connected component, 3 when each component of a disconnected topology agreed on its own, else 1.
"""

from __future__ import annotations

import time
from typing import Any

from .algorithms.exact import solve_exact
from .algorithms.icba import improve
from .algorithms.prim import solve_prim
from .algorithms.sga import solve_greedy
from .core.catalog import ALGORITHMS
from .core.heuristics import HEURISTICS, check_heuristic
from .core.model import Scenario
from .core.scoring import make_result
from .core.validate import scenario_warnings
from .core.verdict import make_verdict
from .sim.simulator import SimConfig, all_agree, simulate


def check_algorithm(name: str) -> str:
    """Return ``name`` if it is an algorithm, else raise ValueError naming the field."""
    if name not in ALGORITHMS:
        raise ValueError(f"algorithm: unknown '{name}' (choose from {', '.join(ALGORITHMS)})")
    return name


def solve(
    scn: Scenario, algorithm: str = "cbba", heuristic: str = "H1", *, weights: Any = None, **sim: Any
) -> dict[str, Any]:
    """Allocate ``scn``'s tasks with ``algorithm``; ``sim`` holds SimConfig fields (topology, drop, ...).

    ``heuristic="auto"`` with ``cbba`` means ``ai-cbba``; ``weights`` (a ``GCNWeights``) replaces the
    shipped selector weights for ``ai-cbba``. The result carries a ``verdict``.
    """
    res = _solve(scn, algorithm, heuristic, weights, sim)
    res["verdict"] = _verdict(scn, res)
    return res


def _verdict(scn: Scenario, res: dict[str, Any]) -> dict[str, Any]:
    comps = res.pop("_components", None) or [list(range(scn.n_agents))]
    return make_verdict(
        converged=res["converged"],
        conflicts=res["conflicts"],
        feasible=res["feasible"],
        components=len(comps),
        agreed_per_component=res.pop("_agreed_per_component", None),
        warnings=scenario_warnings(scn),
    )


def _solve(scn: Scenario, algorithm: str, heuristic: str, weights: Any, sim: dict[str, Any]) -> dict[str, Any]:
    check_algorithm(algorithm)
    if heuristic == "auto":
        algorithm = "ai-cbba" if algorithm in ("cbba", "ai-cbba") else algorithm
    elif algorithm not in ("prim", "exact", "ai-cbba", "oracle"):
        check_heuristic(heuristic)
    config = SimConfig(**sim)
    t0 = time.perf_counter()
    if algorithm == "cbba":
        return _cbba(scn, heuristic, config, "cbba")
    if algorithm == "ai-cbba":
        from .learned import select_heuristic

        chosen, predictions = select_heuristic(scn, weights)
        res = _cbba(scn, chosen, config, "ai-cbba")
        res["predictions"] = predictions
        res["metrics"]["wall_s"] = time.perf_counter() - t0
        return res
    if algorithm == "oracle":
        runs = [_cbba(scn, h, config, "oracle") for h in HEURISTICS]
        best = max(runs, key=lambda r: (r["converged"], r["score"]))
        best["scores"] = {h: r["score"] for h, r in zip(HEURISTICS, runs)}
        best["metrics"]["wall_s"] = time.perf_counter() - t0
        return best
    if algorithm == "icba":
        return _icba(scn, heuristic, config, t0)
    paths = {
        "greedy": lambda: solve_greedy(scn.problem, heuristic),
        "prim": lambda: solve_prim(scn),
        "exact": lambda: solve_exact(scn),
    }[algorithm]()
    return make_result(
        scn,
        algorithm,
        heuristic if algorithm == "greedy" else None,
        paths,
        metrics={"wall_s": time.perf_counter() - t0},
    )


def _cbba(scn: Scenario, heuristic: str, config: SimConfig, name: str) -> dict[str, Any]:
    out = simulate(scn.problem, heuristic, config, mission=scn.name)
    extra = {} if out.connected else {"components": [[scn.agent_ids[i] for i in c] for c in out.components]}
    res = make_result(
        scn,
        name,
        heuristic,
        out.paths,
        converged=out.converged,
        conflicts=out.conflicts,
        metrics=out.metrics(),
        extra=extra,
    )
    return _with_components(res, out, config)


def _with_components(res: dict[str, Any], out: Any, config: SimConfig) -> dict[str, Any]:
    """Private keys for the verdict (popped by ``solve``): the components and whether each agreed
    on its own (a run stopped by an explicit round cap counts as not converged)."""
    capped = config.max_rounds is not None and out.rounds >= config.max_rounds
    res["_components"] = out.components
    res["_agreed_per_component"] = not capped and all(all_agree(out.states, c) for c in out.components)
    return res


def _icba(scn: Scenario, heuristic: str, config: SimConfig, t0: float) -> dict[str, Any]:
    first = simulate(scn.problem, heuristic, config, mission=scn.name)
    paths, kept, runs = improve(scn.problem, first, config)
    metrics = first.metrics()
    for r in runs:
        for key in ("rounds", "messages_sent", "messages_dropped", "bytes_sent"):
            metrics[key] += getattr(r, key)
    metrics.update(wall_s=time.perf_counter() - t0, improvement_rounds=kept)
    res = make_result(
        scn, "icba", heuristic, paths, converged=first.converged, conflicts=first.conflicts, metrics=metrics
    )
    return _with_components(res, first, config)
