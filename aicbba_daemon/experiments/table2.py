"""The paper's Table II (allocation time by number of agents) from real swarm runs.

For each swarm size (2, 4, 6, 8, 10 agents) one swarm of real agent processes over Zenoh allocates
``runs`` uniform scenarios (seeds ``seed``, ``seed + 1``, ...) one mission after the other (the
daemons take each new mission as it is published); the allocation time of a run
is its ``time_to_converge_s`` (mission published -> last state change). The paper's figures
(Chekakta et al. 2024, Table II) stand beside ours; their setup (hardware, task counts) differs,
so the comparison is of orders of magnitude and growth with swarm size, not of exact values.
The swarms run the paper's plain CBBA: ``SwarmOptions.improve`` is off (no improvement phase).
"""

from __future__ import annotations

import csv
import json
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..core.generate import generate
from ..daemon.config import SwarmOptions
from ..daemon.orchestrator import Swarm
from ..files.atomic import atomic_path, write_text
from .plot import pyplot, save_png

SIZES = (2, 4, 6, 8, 10)
#: The paper's Table II: agents -> (min, avg, max, std) allocation time in seconds.
PAPER_TABLE2: dict[int, tuple[float, float, float, float]] = {
    2: (0.0488, 0.5393, 0.9020, 0.2682),
    4: (0.0917, 1.0006, 1.5168, 0.4583),
    6: (0.1372, 1.4613, 2.1640, 0.6599),
    8: (0.2154, 1.9308, 2.8104, 0.8517),
    10: (0.2462, 2.3975, 3.4392, 1.0542),
}
STATS = ("min", "avg", "max", "std")


def _stats(times: list[float]) -> dict[str, float]:
    if not times:
        return {k: float("nan") for k in STATS}
    std = statistics.stdev(times) if len(times) > 1 else 0.0
    return {"min": min(times), "avg": statistics.fmean(times), "max": max(times), "std": std}


def run_size(
    n: int, *, runs: int, tasks: int, heuristic: str, seed: int, log: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """``runs`` missions for one swarm of ``n`` agent processes: statistics of the allocation times."""
    times, detect = [], []
    scns = [generate("uniform", n, tasks, seed + r) for r in range(runs)]
    with Swarm(scns[0].agent_ids, SwarmOptions(heuristic=heuristic, progress=False)) as swarm:
        for r, scn in enumerate(scns):
            result, code = swarm.run(scn, SwarmOptions(heuristic=heuristic, seed=seed + r, progress=False))
            if code == 0:
                times.append(result["metrics"]["time_to_converge_s"])
                detect.append(result["metrics"]["time_to_detect_s"])
            if log is not None:
                log(
                    f"table2: {n} agents, run {r + 1}/{runs}: "
                    + (f"{times[-1]:.4f} s" if code == 0 else "did not converge")
                )
    paper = dict(zip(STATS, PAPER_TABLE2[n]))
    return {
        "agents": n,
        "tasks": tasks,
        "runs": runs,
        "converged": len(times),
        **_stats(times),
        "detect_avg": statistics.fmean(detect) if detect else float("nan"),
        "times": times,
        "paper": paper,
    }


def run_table2(
    *,
    runs: int = 10,
    tasks: int = 20,
    heuristic: str = "H1",
    seed: int = 0,
    sizes: tuple[int, ...] = SIZES,
    log: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Table II rows for ``sizes`` (each a :func:`run_size` dict)."""
    return [run_size(n, runs=runs, tasks=tasks, heuristic=heuristic, seed=seed, log=log) for n in sizes]


def write_outputs(rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """``table2.csv``, ``table2.json`` and (with matplotlib) ``table2.png`` in ``out_dir``."""
    out_dir = Path(out_dir)
    csv_path, json_path = out_dir / "table2.csv", out_dir / "table2.json"
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agents", "tasks", "runs", "converged", *STATS, *(f"paper_{k}" for k in STATS)])
        for r in rows:
            w.writerow(
                [
                    r["agents"],
                    r["tasks"],
                    r["runs"],
                    r["converged"],
                    *(f"{r[k]:.6f}" for k in STATS),
                    *(r["paper"][k] for k in STATS),
                ]
            )
    write_text(json_path, json.dumps(rows, indent=2, default=float) + "\n")
    files = [csv_path, json_path]
    png = _plot(rows, out_dir / "table2.png")
    return files + ([png] if png else [])


def _plot(rows: list[dict[str, Any]], path: Path) -> Path | None:
    plt = pyplot()
    if plt is None:
        return None
    n = [r["agents"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, key, style in (("ours", None, "o-"), ("paper", "paper", "s--")):
        get = (lambda r, k: r[k]) if key is None else (lambda r, k: r["paper"][k])
        avg = [get(r, "avg") for r in rows]
        ax.errorbar(n, avg, yerr=[get(r, "std") for r in rows], fmt=style, capsize=3, label=f"{label} (avg ± std)")
        ax.fill_between(
            n, [get(r, "min") for r in rows], [get(r, "max") for r in rows], alpha=0.15, label=f"{label} (min to max)"
        )
    ax.set_xlabel("agents")
    ax.set_ylabel("allocation time (s)")
    ax.set_yscale("log")
    ax.set_title("Table II: allocation time by swarm size")
    ax.legend()
    fig.tight_layout()
    return save_png(fig, path, dpi=120)
