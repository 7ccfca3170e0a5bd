"""Plain CBBA, AI-CBBA and AI-CBBA with the improvement phase as a fraction of the centralised
reference (PyVRP, ``solve -a pyvrp``), by family and size: ``aicbba experiment reference``.

Each scenario is drawn from held-out seeds (``seed`` and up, never the training dataset's); each
algorithm's score is divided by PyVRP's on the same scenario (a fraction above 1: it beat PyVRP's
time-limited search). Needs the ``pyvrp`` extra; the plot needs matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.catalog import FAMILIES
from ..core.generate import generate
from ..solve import solve
from .plot import pyplot, save_png

#: The series, as (column, label): plain CBBA (H1), AI-CBBA, AI-CBBA with the phase.
SERIES = (("cbba_h1", "CBBA (H1)"), ("ai_cbba", "AI-CBBA"), ("ai_cbba_improve", "AI-CBBA + improvement"))
#: Default held-out seed base.
REFERENCE_SEED = 70_000


def _fraction(score: float, ref: float) -> float:
    return score / ref if ref > 0 else float(score >= ref - 1e-9)


def reference_row(family: str, n: int, m: int, seed: int, time_limit: float) -> dict[str, Any]:
    """One scenario's scores and fractions of PyVRP's."""
    scn = generate(family, n, m, seed=seed)
    ref = solve(scn, "pyvrp", time_limit=time_limit).score
    h1 = solve(scn, "cbba", "H1").score
    ai = solve(scn, "ai-cbba", "auto", improve=True)
    before = ai.metrics["improve"].get("score_before", ai.score)
    row: dict[str, Any] = {"family": family, "size": f"{n}x{m}", "seed": seed, "pyvrp": ref}
    for key, score in zip((k for k, _ in SERIES), (h1, before, ai.score)):
        row[key] = score
        row[f"{key}_fraction"] = _fraction(score, ref)
    row["improve_rounds"] = ai.metrics["improve"].get("rounds", 0)
    return row


def reference_data(
    sizes: Sequence[tuple[int, int]],
    seeds: int,
    seed: int = REFERENCE_SEED,
    time_limit: float = 2.0,
    families: Sequence[str] = FAMILIES,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Rows per scenario, and per size and family the median and minimum fraction of each series."""
    rows = []
    for n, m in sizes:
        for family in families:
            for k in range(seeds):
                rows.append(reference_row(family, n, m, seed + k, time_limit))
                if progress:
                    progress(1)
    summary: dict[str, Any] = {}
    for n, m in sizes:
        size = f"{n}x{m}"
        for family in [*families, "all"]:
            sel = [r for r in rows if r["size"] == size and family in (r["family"], "all")]
            summary[f"{size} {family}"] = {
                key: {
                    "median": statistics.median(r[f"{key}_fraction"] for r in sel),
                    "min": min(r[f"{key}_fraction"] for r in sel),
                }
                for key, _ in SERIES
            } | {"n": len(sel)}
    return {"rows": rows, "metrics": summary}


def plot_reference(data: dict[str, Any], out: Path) -> list[Path]:
    """Bars of the median fraction of PyVRP's score (whiskers down to the minimum) per size and family."""
    plt = pyplot()
    if plt is None:
        return []
    groups = [g for g in data["metrics"] if not g.endswith(" all")]
    x = np.arange(len(groups))
    fig, ax = plt.subplots(figsize=(max(8, len(groups) * 0.8), 4.5))
    for k, (key, label) in enumerate(SERIES):
        med = np.array([data["metrics"][g][key]["median"] for g in groups])
        low = np.array([data["metrics"][g][key]["min"] for g in groups])
        ax.bar(x + (k - 1) * 0.27, med, 0.27, yerr=[med - low, np.zeros_like(med)], capsize=2, label=label)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="PyVRP (reference)")
    lows = [data["metrics"][g][key]["min"] for g in groups for key, _ in SERIES]
    ax.set_ylim(max(0.0, min(lows) - 0.05), 1.05)
    ax.set_xticks(x, groups, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("score / PyVRP's (median, whisker to min)")
    ax.set_title("Closer to the centralised reference: plain CBBA, AI-CBBA, AI-CBBA + improvement phase")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return [save_png(fig, out / "reference.png")]
