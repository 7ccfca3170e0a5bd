"""The one entry point every interface calls: ``solve(scenario, algorithm, heuristic) -> result``.

Algorithms: ``cbba`` (the simulator, one heuristic), ``ai-cbba`` (the learned selector picks the
heuristic, then CBBA), ``oracle`` (CBBA with each heuristic, keep the best score), ``icba``,
``greedy`` (SGA), ``prim``, ``exact`` and ``pyvrp`` (the centralised reference, an optional
extra); ``improve=True`` runs the improvement phase after ``cbba`` or ``ai-cbba``
(``algorithms/improve.py``); the simulated network is a ``SimConfig`` (a frozen
dataclass). The result is a ``core.scoring.Result`` (``to_json()``: the contract's document) with
metrics and a ``verdict`` (``core.verdict``): exit code 0 when converged, conflict-free and
feasible on one connected component, 3 when each component of a disconnected topology agreed on
its own, else 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from .algorithms.exact import solve_exact
from .algorithms.icba import improve
from .algorithms.improve import improve_paths
from .algorithms.prim import solve_prim
from .algorithms.pyvrp_ref import DEFAULT_TIME_LIMIT, import_pyvrp, solve_pyvrp
from .algorithms.sga import solve_greedy
from .core.catalog import ALGORITHMS, IMPROVABLE
from .core.heuristics import HEURISTICS, check_heuristic
from .core.model import Scenario
from .core.scoring import Result, paths_from_assignment, score_paths
from .core.validate import scenario_warnings
from .core.verdict import make_verdict
from .sim.simulator import SimConfig, SimOutcome, all_agree, simulate


def check_algorithm(name: str) -> str:
    """Return ``name`` if it is an algorithm, else raise ValueError naming the field."""
    if name not in ALGORITHMS:
        raise ValueError(f"algorithm: unknown '{name}' (choose from {', '.join(ALGORITHMS)})")
    return name


@dataclass(frozen=True)
class Split:
    """How a simulated run's agents split: how many components, and whether each agreed on its
    own (a run stopped by an explicit round cap counts as not agreed). Feeds the verdict."""

    components: int = 1
    agreed: bool | None = None


def solve(
    scn: Scenario,
    algorithm: str = "cbba",
    heuristic: str = "H1",
    *,
    network: SimConfig = SimConfig(),
    weights: Any = None,
    time_limit: float | None = None,
    improve: bool = False,
) -> Result:
    """Allocate ``scn``'s tasks with ``algorithm`` over the simulated ``network`` (topology, drop,
    delay, seed, ...; the centralised algorithms ignore it).

    ``heuristic="auto"`` with ``cbba`` means ``ai-cbba``; ``weights`` (a ``GCNWeights``) replaces the
    shipped selector weights for ``ai-cbba``; ``time_limit`` is ``pyvrp``'s search time in seconds
    (default 2). ``improve`` runs the improvement phase after CBBA's consensus (``cbba`` and
    ``ai-cbba`` only; ``algorithms/improve.py``): off here, so library callers (the paper's
    figures, the seeded results, the selector's training) get plain CBBA; the CLI turns it on.
    The result carries a ``verdict``.
    """
    if time_limit is not None and algorithm != "pyvrp":
        raise ValueError(f"time_limit: only for the pyvrp algorithm (not {algorithm})")
    if improve and algorithm not in IMPROVABLE:
        raise ValueError(f"improve: only for {' and '.join(IMPROVABLE)} (not {algorithm})")
    res, split = _solve(scn, algorithm, heuristic, weights, network, time_limit)
    if improve:
        _improve(scn, res)
    res.verdict = make_verdict(
        converged=res.converged,
        conflicts=res.conflicts,
        feasible=res.feasible,
        components=split.components,
        agreed_per_component=split.agreed,
        warnings=scenario_warnings(scn),
    )
    return res


def _solve(
    scn: Scenario, algorithm: str, heuristic: str, weights: Any, config: SimConfig, time_limit: float | None
) -> tuple[Result, Split]:
    check_algorithm(algorithm)
    if heuristic == "auto":
        algorithm = "ai-cbba" if algorithm in ("cbba", "ai-cbba") else algorithm
    elif algorithm not in ("prim", "exact", "pyvrp", "ai-cbba", "oracle"):
        check_heuristic(heuristic)
    scn.problem  # noqa: B018  (the arrays are built once per scenario: not the algorithm's time)
    if algorithm == "prim":
        from .algorithms.prim import preload

        preload()  # wall_s is the work, not scipy's one-time import
    if algorithm == "pyvrp":
        import_pyvrp()  # likewise pyvrp's import; a missing extra fails here, naming it
    t0 = time.perf_counter()
    if algorithm == "cbba":
        return _cbba(scn, heuristic, config, "cbba")
    if algorithm == "ai-cbba":
        from .learned import select_heuristic

        chosen, predictions = select_heuristic(scn, weights)
        res, split = _cbba(scn, chosen, config, "ai-cbba")
        res.predictions = predictions
        res.metrics["wall_s"] = time.perf_counter() - t0
        return res, split
    if algorithm == "oracle":
        runs = [_cbba(scn, h, config, "oracle") for h in HEURISTICS]
        best, split = max(runs, key=lambda r: (r[0].converged, r[0].score))
        best.scores = {h: r.score for h, (r, _) in zip(HEURISTICS, runs)}
        best.metrics["wall_s"] = time.perf_counter() - t0
        return best, split
    if algorithm == "icba":
        return _icba(scn, heuristic, config, t0)
    paths = {
        "greedy": lambda: solve_greedy(scn.problem, heuristic),
        "prim": lambda: solve_prim(scn),
        "exact": lambda: solve_exact(scn),
        "pyvrp": lambda: solve_pyvrp(scn, DEFAULT_TIME_LIMIT if time_limit is None else time_limit),
    }[algorithm]()
    res = score_paths(
        scn,
        algorithm,
        heuristic if algorithm == "greedy" else None,
        paths,
        metrics={"wall_s": time.perf_counter() - t0},
    )
    return res, Split()


def _cbba(scn: Scenario, heuristic: str, config: SimConfig, name: str) -> tuple[Result, Split]:
    out = simulate(scn.problem, heuristic, config, mission=scn.name)
    res = score_paths(
        scn, name, heuristic, out.paths, converged=out.converged, conflicts=out.conflicts, metrics=out.metrics()
    )
    if not out.connected:
        res.components = [[scn.agent_ids[i] for i in c] for c in out.components]
    return res, _split(out, config)


def _improve(scn: Scenario, res: Result) -> None:
    """Run the improvement phase on ``res``'s agreed allocation, in place: the assignment and its
    figures become the improved ones; ``metrics.improve`` reports the phase (or why it was skipped)."""
    if not (res.converged and res.conflicts == 0 and res.feasible and res.components is None):
        res.metrics["improve"] = {"skipped": "the allocation is not agreed, conflict-free and feasible"}
        return
    t0 = time.perf_counter()
    phase = improve_paths(scn.problem, paths_from_assignment(scn, res.assignment))
    wall = time.perf_counter() - t0
    better = score_paths(scn, res.algorithm, res.heuristic, phase.paths)
    for name in (
        "assignment",
        "score",
        "total_distance",
        "average_distance",
        "tasks_assigned",
        "conflicts",
        "feasible",
    ):
        setattr(res, name, getattr(better, name))
    res.metrics["improve"] = {**phase.metrics(), "wall_s": wall}
    res.metrics["wall_s"] = res.metrics.get("wall_s", 0.0) + wall


def _split(out: SimOutcome, config: SimConfig) -> Split:
    capped = config.max_rounds is not None and out.rounds >= config.max_rounds
    agreed = not capped and all(all_agree(out.states, c) for c in out.components)
    return Split(max(1, len(out.components)), agreed)


def _icba(scn: Scenario, heuristic: str, config: SimConfig, t0: float) -> tuple[Result, Split]:
    first = simulate(scn.problem, heuristic, config, mission=scn.name)
    paths, kept, runs = improve(scn.problem, first, config)
    metrics = first.metrics()
    for r in runs:
        for key in ("rounds", "messages_sent", "messages_dropped", "bytes_sent"):
            metrics[key] += getattr(r, key)
    metrics.update(wall_s=time.perf_counter() - t0, improvement_rounds=kept)
    res = score_paths(
        scn, "icba", heuristic, paths, converged=first.converged, conflicts=first.conflicts, metrics=metrics
    )
    return res, _split(first, config)
