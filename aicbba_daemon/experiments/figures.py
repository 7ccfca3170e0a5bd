"""The paper's figures 3-5 (and an optimality table) as data, CSV and optional PNG plots.

Every experiment is seeded and draws scenarios the selector never saw in training (a seed other
than the training dataset's). The figures that reproduce the paper use plain CBBA (``solve``
without the improvement phase: its ``improve`` is off by default), as the paper does; the
improvement phase is measured apart (``benchmarks/reference_gap.py``). Matplotlib is imported
only when plotting (the ``plot`` extra).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.model import Scenario
from ..core.validate import scenario_from_dict
from ..files.atomic import atomic_path
from ..learned import predict
from ..learned.dataset import generate_records, selection_metrics
from ..learned.gcn import HEURISTICS, GCNWeights
from ..solve import solve
from .plot import pyplot, save_png

FIG5_ALGORITHMS = ("cbba", "icba", "prim", "ai-cbba")
Progress = Callable[[int], None] | None


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """Write dict rows (same keys) as CSV, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else [])
        w.writeheader()
        w.writerows(rows)
    return path


def fig3_data(
    count: int, seed: int, weights: GCNWeights | None = None, workers: int | None = None, progress: Progress = None
) -> dict[str, Any]:
    """Real (CBBA) and predicted score per heuristic on ``count`` unseen scenarios."""
    rows = []
    for rec in generate_records(count, seed, workers, progress, solver=solve):
        scn = scenario_from_dict(rec["scenario"])
        pred = predict(scn, weights)
        row: dict[str, Any] = {"scenario": scn.name, "total_reward": float(scn.problem.reward.sum())}
        for h, real in zip(HEURISTICS, rec["scores"]):
            row[f"real_{h}"], row[f"pred_{h}"] = real, pred[h]
        rows.append(row)
    reals = np.array([[r[f"real_{h}"] for h in HEURISTICS] for r in rows])
    preds = np.array([[r[f"pred_{h}"] for h in HEURISTICS] for r in rows])
    metrics = selection_metrics(preds, reals)
    metrics["r2"] = {h: _r2(preds[:, k], reals[:, k]) for k, h in enumerate(HEURISTICS)}
    return {"rows": rows, "metrics": metrics}


def _r2(pred: np.ndarray, real: np.ndarray) -> float:
    ss = float(((real - real.mean()) ** 2).sum())
    return float(1 - ((real - pred) ** 2).sum() / ss) if ss > 0 else float("nan")


def plot_fig3(data: dict[str, Any], out: Path, bars: int = 10) -> list[Path]:
    """Bars of real vs predicted for the first ``bars`` scenarios per heuristic, and scatters of both
    divided by the mission's total reward (so that one large mission does not squash the rest)."""
    plt = pyplot()
    if plt is None:
        return []
    rows = data["rows"]
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    idx = np.arange(min(bars, len(rows)))
    for k, h in enumerate(HEURISTICS):
        real = np.array([r[f"real_{h}"] for r in rows])
        pred = np.array([r[f"pred_{h}"] for r in rows])
        ax = axes[0, k]
        ax.bar(idx - 0.2, real[idx], 0.4, label="real (CBBA)")
        ax.bar(idx + 0.2, pred[idx], 0.4, label="predicted (GCN)")
        ax.set_title(h)
        ax.set_xlabel("test scenario")
        ax.legend(fontsize=7)
        ax = axes[1, k]
        scale = np.array([max(r.get("total_reward", 1.0), 1e-12) for r in rows])
        rn, pn = real / scale, pred / scale
        ax.scatter(rn, pn, s=6)
        lim = [min(rn.min(), pn.min()), max(rn.max(), pn.max())]
        ax.plot(lim, lim, "k--", lw=0.8)
        ax.set_title(f"{h}: R^2={data['metrics']['r2'][h]:.3f}, r={data['metrics']['pearson'][h]:.3f}")
        ax.set_xlabel("real score / total reward")
        ax.set_ylabel("predicted score / total reward")
    fig.tight_layout()
    return [save_png(fig, out / "fig3.png")]


def fig4_data(count: int, seed: int, workers: int | None = None, progress: Progress = None) -> dict[str, Any]:
    """AI-CBBA vs CBBA with H1 vs the real best score (oracle) over ``count`` unseen scenarios."""
    rows = []
    for rec in generate_records(count, seed, workers, progress, solver=solve):
        scn = scenario_from_dict(rec["scenario"])
        ai = solve(scn, "ai-cbba", "auto")
        rows.append(
            {
                "scenario": scn.name,
                "ai_cbba": ai.score,
                "ai_heuristic": ai.heuristic,
                "cbba_h1": rec["scores"][0],
                "real_best": max(rec["scores"]),
                "best_heuristic": HEURISTICS[int(np.argmax(rec["scores"]))],
            }
        )
    ais, h1, best = (np.array([r[k] for r in rows]) for k in ("ai_cbba", "cbba_h1", "real_best"))
    summary = {
        "n": len(rows),
        "ai_mean": float(ais.mean()),
        "cbba_h1_mean": float(h1.mean()),
        "real_best_mean": float(best.mean()),
        "ai_over_best": float(ais.mean() / best.mean()),
        "h1_over_best": float(h1.mean() / best.mean()),
    }
    return {"rows": rows, "metrics": summary}


def plot_fig4(data: dict[str, Any], out: Path) -> list[Path]:
    """Two panels as the paper's Figure 4: AI-CBBA vs real best, CBBA-H1 vs real best."""
    plt = pyplot()
    if plt is None:
        return []
    rows = data["rows"]
    x = np.arange(1, len(rows) + 1)
    best = [r["real_best"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), sharey=True)
    for ax, key, label in ((axes[0], "ai_cbba", "AI-CBBA"), (axes[1], "cbba_h1", "CBBA (H1)")):
        ax.plot(x, best, "k-o", ms=3, label="real best score (oracle)")
        ax.plot(x, [r[key] for r in rows], "-s", ms=3, label=label)
        ax.set_xlabel("scenario")
        ax.set_title(f"{label} vs real best")
        ax.legend()
    axes[0].set_ylabel("score")
    fig.tight_layout()
    return [save_png(fig, out / "fig4.png")]


def fig5_scenario(n_agents: int, n_tasks: int, seed: int) -> Scenario:
    """A uniform scenario with unlimited energy and capacity whose rewards, ``U[300, 400]``, exceed
    twice the mission's diagonal (141): every insertion detour is paid for, so every task is
    worth doing (and the rewards stay inside the training distribution)."""
    from ..core.generate import generate

    doc = generate("uniform", n_agents, n_tasks, seed, name=f"fig5-{n_agents}x{n_tasks}-s{seed}").to_json()
    rng = np.random.default_rng(seed)
    for t in doc["tasks"]:
        t["reward"] = round(float(rng.uniform(300.0, 400.0)), 1)
    for a in doc["agents"]:
        a["energy"], a["capacity"] = None, None
    return scenario_from_dict(doc)


def fig5_data(tasks: Sequence[int], seeds: int, n_agents: int, progress: Progress = None) -> dict[str, Any]:
    """Average distance, score and tasks assigned per algorithm against the number of tasks."""
    rows = []
    for m in tasks:
        acc: dict[str, list[list[float]]] = {a: [] for a in FIG5_ALGORITHMS}
        for s in range(seeds):
            scn = fig5_scenario(n_agents, m, 1000 + s)
            for alg in FIG5_ALGORITHMS:
                r = solve(scn, alg, "auto" if alg == "ai-cbba" else "H1")
                acc[alg].append([r.average_distance, r.score, r.tasks_assigned])
            if progress:
                progress(1)
        for alg, vals in acc.items():
            v = np.array(vals)
            rows.append(
                {
                    "tasks": m,
                    "algorithm": alg,
                    "average_distance": float(v[:, 0].mean()),
                    "score": float(v[:, 1].mean()),
                    "tasks_assigned": float(v[:, 2].mean()),
                }
            )
    summary = {
        alg: {
            k: float(np.mean([r[k] for r in rows if r["algorithm"] == alg]))
            for k in ("average_distance", "score", "tasks_assigned")
        }
        for alg in FIG5_ALGORITHMS
    }
    return {
        "rows": rows,
        "metrics": {"n_agents": n_agents, "seeds": seeds, "tasks": list(tasks), "mean_over_task_counts": summary},
    }


def plot_fig5(data: dict[str, Any], out: Path) -> list[Path]:
    """Average distance vs tasks (as the paper's Figure 5), with score and tasks assigned beside."""
    plt = pyplot()
    if plt is None:
        return []
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    keys = (("average_distance", "average distance"), ("score", "score"), ("tasks_assigned", "tasks assigned"))
    for ax, (key, label) in zip(axes, keys):
        for alg in FIG5_ALGORITHMS:
            rows = [r for r in data["rows"] if r["algorithm"] == alg]
            ax.plot([r["tasks"] for r in rows], [r[key] for r in rows], "-o", ms=3, label=alg)
        ax.set_xlabel("number of tasks")
        ax.set_ylabel(label)
        ax.legend()
    fig.tight_layout()
    return [save_png(fig, out / "fig5.png")]


def optimality_data(per_family: int, seed: int, progress: Progress = None) -> dict[str, Any]:
    """AI-CBBA's and CBBA-H1's mean score over the exact optimum on small scenarios, per family."""
    from ..core.generate import FAMILIES, generate

    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    for fam in FAMILIES:
        for _ in range(per_family):
            scn = generate(fam, int(rng.integers(2, 4)), int(rng.integers(5, 9)), int(rng.integers(2**31 - 1)))
            opt = solve(scn, "exact").score
            ai, h1 = solve(scn, "ai-cbba", "auto").score, solve(scn, "cbba", "H1").score
            rows.append(
                {
                    "family": fam,
                    "scenario": scn.name,
                    "exact": opt,
                    "ai_cbba": ai,
                    "cbba_h1": h1,
                    "oracle": solve(scn, "oracle").score,
                }
            )
            if progress:
                progress(1)
    summary = {}
    for fam in FAMILIES:
        fr = [r for r in rows if r["family"] == fam]
        opt = sum(r["exact"] for r in fr)
        summary[fam] = {
            "ai_cbba_ratio": _ratio(fr, "ai_cbba"),
            "cbba_h1_ratio": _ratio(fr, "cbba_h1"),
            "oracle_ratio": _ratio(fr, "oracle"),
            "n": len(fr),
            "exact_mean": opt / max(len(fr), 1),
        }
    return {"rows": rows, "metrics": summary}


def plot_optimality(data: dict[str, Any], out: Path) -> list[Path]:
    """Bars of the mean score over the exact optimum per family, for AI-CBBA, CBBA-H1 and the oracle."""
    plt = pyplot()
    if plt is None:
        return []
    fams = list(data["metrics"])
    x = np.arange(len(fams))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for k, (key, label) in enumerate(
        (("ai_cbba_ratio", "AI-CBBA"), ("cbba_h1_ratio", "CBBA (H1)"), ("oracle_ratio", "oracle (best of H1-H4)"))
    ):
        ax.bar(x + (k - 1) * 0.27, [data["metrics"][f][key] for f in fams], 0.27, label=label)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="exact optimum")
    lows = [data["metrics"][f][key] for f in fams for key in ("ai_cbba_ratio", "cbba_h1_ratio", "oracle_ratio")]
    ax.set_ylim(max(0.0, min(lows) - 0.05), 1.02)
    ax.set_xticks(x, fams)
    ax.set_ylabel("mean score / exact optimum")
    ax.set_title("Optimality on small scenarios, per family")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=8)
    fig.tight_layout()
    return [save_png(fig, out / "optimality.png")]


def _ratio(rows: Sequence[dict[str, Any]], key: str) -> float:
    """Mean per-scenario ratio to the optimum (scenarios whose optimum is 0 count as 1 if matched)."""
    vals = [r[key] / r["exact"] if r["exact"] > 0 else float(r[key] >= r["exact"] - 1e-9) for r in rows]
    return float(np.mean(vals)) if vals else float("nan")
