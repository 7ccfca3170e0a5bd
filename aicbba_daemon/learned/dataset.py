"""Training data: CBBA's real score with each heuristic on many seeded scenarios.

A scenario is drawn from a spec: a family of ``core.generate`` (all six), 2-10 agents, 5-60
tasks, 2-D or 3-D, then reshaped so that the choice of heuristic matters: rewards rescaled
(log-uniform x0.25-x10) and spread (log-normal noise), energy budgets rescaled (log-uniform
x0.25-x4), made unlimited or imposed on unlimited families, capacities redrawn. Each spec has
its own child of one ``np.random.SeedSequence(seed)``, so a dataset is reproducible and
independent of how many worker processes generate it.

File format: gzip JSON lines. The first line is a header (``{"kind": "aicbba-dataset", ...}``),
each further line a record ``{"scenario": {...}, "spec": {...}, "scores": [H1..H4],
"tasks_assigned": [...], "converged": [...]}``.
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.model import Scenario
from ..core.scoring import Result
from ..core.validate import scenario_from_dict
from .gcn import HEURISTICS

DATASET_KIND = "aicbba-dataset"
DATASET_VERSION = 1
DESCRIPTION = (
    "CBBA (full topology, no drops) real score with H1-H4 on seeded scenarios: all six "
    "families, 2-10 agents, 5-60 tasks, 15% 3-D, rewards x0.25-x10 log-uniform with log-normal "
    "spread 0/0.5/1, finite budgets x0.25-x4, 20% unlimited, 20% imposed, 25% capacities redrawn"
)
#: What ``--improve`` datasets score instead: each heuristic's allocation after the improvement phase.
IMPROVED = "CBBA then the improvement phase (solve(..., improve=True))"
AGENTS = (2, 10)
TASKS = (5, 60)


@dataclass(frozen=True)
class Record:
    """One scenario and CBBA's real score with each heuristic (``HEURISTICS`` order)."""

    scenario: Scenario
    scores: tuple[float, ...]
    spec: dict[str, Any]
    tasks_assigned: tuple[int, ...] = ()


def describe(improve: bool) -> str:
    """The data description of a dataset scored plain (``DESCRIPTION``) or after the phase."""
    if not improve:
        return DESCRIPTION
    return DESCRIPTION.replace("CBBA (full topology, no drops)", f"{IMPROVED} (full topology, no drops)", 1)


def draw_spec(seed_seq: np.random.SeedSequence, index: int) -> dict[str, Any]:
    """The generation parameters of one scenario, from its own seed sequence."""
    from ..core.generate import FAMILIES

    rng = np.random.default_rng(seed_seq)
    return {
        "index": index,
        "family": FAMILIES[int(rng.integers(len(FAMILIES)))],
        "n_agents": int(rng.integers(AGENTS[0], AGENTS[1] + 1)),
        "n_tasks": int(rng.integers(TASKS[0], TASKS[1] + 1)),
        "dim": 3 if rng.random() < 0.15 else 2,
        "seed": int(rng.integers(2**31 - 1)),
        "reward_scale": float(math.exp(rng.uniform(math.log(0.25), math.log(10.0)))),
        "reward_spread": float(rng.choice([0.0, 0.5, 1.0])),
        "energy_scale": float(math.exp(rng.uniform(math.log(0.25), math.log(4.0)))),
        "energy_mode": str(rng.choice(["keep", "keep", "keep", "unlimited", "impose"])),
        "capacity_mode": str(rng.choice(["keep", "keep", "keep", "redraw"])),
        "tweak_seed": int(rng.integers(2**31 - 1)),
    }


def _reshape_agents(doc: dict, spec: dict[str, Any], rng: np.random.Generator) -> None:
    m = len(doc["tasks"])
    for a in doc["agents"]:
        energy = a.get("energy")
        if spec["energy_mode"] == "unlimited":
            a["energy"] = None
        elif energy is None and spec["energy_mode"] == "impose":
            a["energy"] = round(float(rng.uniform(100.0, 250.0)) * spec["energy_scale"], 2)
        elif energy is not None:
            a["energy"] = round(energy * spec["energy_scale"], 2)
        if spec["capacity_mode"] == "redraw":
            a["capacity"] = int(rng.integers(1, max(2, m) + 1))


def build_scenario(spec: dict[str, Any]) -> Scenario:
    """The scenario a spec describes (deterministic)."""
    from ..core.generate import generate

    base = generate(
        spec["family"],
        spec["n_agents"],
        spec["n_tasks"],
        spec["seed"],
        dim=spec["dim"],
        name=f"ds{spec['index']}-{spec['family']}-{spec['n_agents']}x{spec['n_tasks']}",
    )
    doc = base.to_json()
    rng = np.random.default_rng(spec["tweak_seed"])
    noise = rng.lognormal(0.0, spec["reward_spread"], size=len(doc["tasks"])) if spec["reward_spread"] else 1.0
    for t, f in zip(doc["tasks"], np.broadcast_to(noise, (len(doc["tasks"]),))):
        t["reward"] = round(t["reward"] * spec["reward_scale"] * float(f), 2)
    _reshape_agents(doc, spec, rng)
    doc["meta"] = {**(doc.get("meta") or {}), "dataset_spec": spec}
    return scenario_from_dict(doc)


#: ``solve(scn, algorithm, heuristic) -> result``: the caller's solver (``aicbba_daemon.solve.solve``,
#: which sits above this room: it runs the selector that this data trains).
Solver = Callable[[Scenario, str, str], Result]


def heuristic_results(scn: Scenario, solver: Solver) -> list[Result]:
    """The engine's CBBA result with each heuristic (``HEURISTICS`` order)."""
    return [solver(scn, "cbba", h) for h in HEURISTICS]


def _worker(spec: dict[str, Any], solver: Solver) -> dict[str, Any]:
    scn = build_scenario(spec)
    res = heuristic_results(scn, solver)
    return {
        "scenario": scn.to_json(),
        "spec": spec,
        "scores": [r.score for r in res],
        "tasks_assigned": [r.tasks_assigned for r in res],
        "converged": [bool(r.converged) for r in res],
    }


def specs(count: int, seed: int) -> list[dict[str, Any]]:
    """``count`` specs from ``np.random.SeedSequence(seed)``."""
    children = np.random.SeedSequence(seed).spawn(count)
    return [draw_spec(c, k) for k, c in enumerate(children)]


def generate_records(
    count: int,
    seed: int,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    *,
    solver: Solver,
) -> Iterator[dict[str, Any]]:
    """Yield raw records in spec order, computed over ``workers`` processes (default: all cores);
    ``solver`` (a module-level function, for the workers to find it) runs CBBA."""
    from .parallel import imap

    yield from imap(partial(_worker, solver=solver), specs(count, seed), workers, chunksize=4, progress=progress)


def write_dataset(path: str | Path, records: Iterable[dict[str, Any]], header: dict[str, Any]) -> int:
    """Write the header and records as gzip JSON lines; return the record count.

    The file appears only once every record is written (a temporary file and a rename): an
    interrupted run leaves no partial dataset behind.
    """
    from ..files.atomic import atomic_path

    n = 0
    with atomic_path(path) as tmp, gzip.open(tmp, "wt", encoding="utf-8") as fh:
        fh.write(json.dumps({"kind": DATASET_KIND, "version": DATASET_VERSION, **header}) + "\n")
        for rec in records:
            fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
            n += 1
    return n


def read_dataset(path: str | Path) -> tuple[dict[str, Any], list[Record]]:
    """Read a dataset file: (header, records). Raises ValueError naming what is wrong: not a gzip
    JSON-lines dataset, a bad record, or fewer records than the header's ``count`` (a partial file)."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"dataset: {p} is a directory (expected a dataset .jsonl.gz file)")
    if not p.is_file():
        raise ValueError(f"dataset: no such file {p}")
    try:
        with gzip.open(p, "rt", encoding="utf-8") as fh:
            header = json.loads(fh.readline() or "{}")
            if not isinstance(header, dict) or header.get("kind") != DATASET_KIND:
                kind = header.get("kind") if isinstance(header, dict) else None
                raise ValueError(f"dataset: {p} is not an aicbba dataset (kind={kind!r})")
            recs = [json.loads(line) for line in fh if line.strip()]
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"dataset: {p} is not a gzip JSON-lines dataset written by aicbba dataset generate "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    expected = header.get("count")
    if isinstance(expected, int) and len(recs) != expected:
        raise ValueError(f"dataset: {p} holds {len(recs)} records but its header says {expected} (a partial file?)")
    try:
        out = [
            Record(
                scenario=scenario_from_dict(r["scenario"]),
                scores=tuple(r["scores"]),
                spec=r.get("spec", {}),
                tasks_assigned=tuple(r.get("tasks_assigned", ())),
            )
            for r in recs
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"dataset: {p} has a malformed record ({exc})") from None
    return header, out


def split_indices(n: int, fractions: tuple[float, float], rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Seeded train/validation/test index split."""
    perm = rng.permutation(n)
    a = int(round(fractions[0] * n))
    b = a + max(1, int(round(fractions[1] * n)))
    return np.sort(perm[:a]), np.sort(perm[a:b]), np.sort(perm[b:])


def ties(scores: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """(K, 4) bool: which heuristics reach the best real score of each scenario."""
    best = scores.max(axis=1, keepdims=True)
    return scores >= best - rtol * np.maximum(1.0, np.abs(best))


def distribution_stats(scores: np.ndarray) -> dict[str, Any]:
    """How often each heuristic is (one of) the best, and the oracle's gain over fixed choices."""
    best = ties(scores)
    oracle = scores.max(axis=1)
    means = scores.mean(axis=0)
    fixed = int(np.argmax(means))
    denom = max(abs(float(oracle.mean())), 1e-12)
    return {
        "n": int(len(scores)),
        "win_rate": {h: float(best[:, k].mean()) for k, h in enumerate(HEURISTICS)},
        "sole_win_rate": {h: float((best[:, k] & (best.sum(1) == 1)).mean()) for k, h in enumerate(HEURISTICS)},
        "all_tied": float(best.all(axis=1).mean()),
        "mean_score": {h: float(means[k]) for k, h in enumerate(HEURISTICS)},
        "oracle_mean": float(oracle.mean()),
        "best_fixed": HEURISTICS[fixed],
        "oracle_gap": float(oracle.mean() - means[fixed]),
        "oracle_gap_rel": float((oracle.mean() - means[fixed]) / denom),
    }


def selection_metrics(pred: np.ndarray, real: np.ndarray) -> dict[str, Any]:
    """Pearson per heuristic, selection accuracy (ties count), AI-CBBA vs oracle and fixed."""
    pearson = {h: float(np.corrcoef(pred[:, k], real[:, k])[0, 1]) for k, h in enumerate(HEURISTICS)}
    pick = np.argmax(pred, axis=1)
    chosen = real[np.arange(len(real)), pick]
    oracle = real.max(axis=1)
    means = real.mean(axis=0)
    fixed = int(np.argmax(means))
    return {
        "pearson": pearson,
        "selection_accuracy": float(ties(real)[np.arange(len(real)), pick].mean()),
        "within_1pct_of_oracle": float((chosen >= oracle - 0.01 * np.abs(oracle)).mean()),
        "gap_closed": float((chosen.mean() - means[fixed]) / max(oracle.mean() - means[fixed], 1e-12)),
        "ai_mean": float(chosen.mean()),
        "oracle_mean": float(oracle.mean()),
        "ai_over_oracle": float(chosen.mean() / oracle.mean()),
        "best_fixed": HEURISTICS[fixed],
        "best_fixed_mean": float(means[fixed]),
        "ai_minus_best_fixed": float(chosen.mean() - means[fixed]),
        "picked": {h: int((pick == k).sum()) for k, h in enumerate(HEURISTICS)},
    }


def scores_of(records: Sequence[Record]) -> np.ndarray:
    """(K, 4) real scores of records."""
    return np.array([r.scores for r in records], dtype=float)
