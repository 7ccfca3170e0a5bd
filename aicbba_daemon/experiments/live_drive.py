"""``aicbba experiment live --drive SPEED``: robots drive their plans while tasks arrive, in
process (docs/live.md, "Live experiments").

Each stream is a seeded scenario run to convergence; its task events (``live.stream``: one new
task each, every fourth also cancels one) arrive one every ``1 / rate`` seconds of simulated
time while the robots drive at ``speed`` (``sim/drive.py``). The same stream runs under each
replan policy and each heuristic (``auto``: AI-CBBA, the learned selector's pick for the stream's
scenario, numpy inference). Per run: reward banked in all and over time, tasks done and never
done, each task's wait from its arrival to its completion (mean, 90th percentile), churn, rounds,
messages and bytes per task event, and whether every outcome converged conflict-free and
feasible from the robots' reports. Per heuristic and policy: their means over the streams.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.generate import generate
from ..core.model import Scenario
from ..sim.drive import drive
from ..sim.live import LiveSimulation
from ..sim.simulator import SimConfig
from .live import POLICIES, stream
from .plot import pyplot, save_png

GRID = 40  # points of each banked-over-time curve kept in the JSON


def _curve(banked: list[tuple[float, float]], t_end: float) -> list[float]:
    """The reward banked at ``GRID`` evenly spaced times from 0 to ``t_end``."""
    ts, vals = [t for t, _ in banked], [b for _, b in banked]
    grid = np.linspace(0.0, max(t_end, 1e-9), GRID)
    idx = np.searchsorted(ts, grid, side="right") - 1
    return [round(vals[max(0, i)], 4) for i in idx]


def pick(heuristic: str, scn: Scenario) -> str:
    """The heuristic a run uses: ``heuristic``, or for ``auto`` (AI-CBBA) the learned selector's
    pick for ``scn`` (numpy inference)."""
    if heuristic != "auto":
        return heuristic
    from ..learned import select_heuristic

    return select_heuristic(scn)[0]


def wait_stats(waits: Iterable[float]) -> dict[str, float | None]:
    """``mean_wait_s`` and ``p90_wait_s`` of the tasks' waits from arrival to done (None: none done)."""
    ws = sorted(waits)
    return {
        "mean_wait_s": round(statistics.fmean(ws), 4) if ws else None,
        "p90_wait_s": round(float(np.percentile(ws, 90)), 4) if ws else None,
    }


def live_drive_data(
    n: int,
    m: int,
    streams: int,
    events: int,
    *,
    speed: float,
    rate: float,
    seed: int = 0,
    family: str = "uniform",
    heuristics: Sequence[str] = ("H1",),
    policies: Sequence[str] = POLICIES,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Rows per stream, heuristic and policy; metrics per heuristic and policy (see the module doc)."""
    rows: list[dict[str, Any]] = []
    for s in range(streams):
        scn = generate(family, n, m, seed=seed + s)
        arrivals = [
            ((k + 1) / rate, add, cancel) for k, (add, cancel) in enumerate(stream(seed + s, scn.task_ids, events))
        ]
        for h in heuristics:
            chosen = pick(h, scn)
            for policy in policies:
                out = drive(LiveSimulation(scn, chosen, SimConfig(seed=seed + s), policy=policy), speed, arrivals)
                k = max(1, len(out.churn))
                rows.append(
                    {
                        "stream": s,
                        "heuristic": h,
                        "chosen": chosen,
                        "policy": policy,
                        "banked": round(out.banked[-1][1], 4),
                        "done": len(out.waits),
                        "undone": len(out.undone),
                        **wait_stats(out.waits.values()),
                        "churn_per_event": round(sum(out.churn) / k, 4),
                        "rounds_per_event": round(out.rounds / k, 2),
                        "messages_per_event": round(out.messages / k, 1),
                        "bytes_per_event": round(out.bytes / k, 1),
                        "t_end_s": round(out.t_end, 4),
                        "ok": out.ok,
                        "problems": out.problems[:3],
                        "curve": _curve(out.banked, out.t_end),
                    }
                )
            if progress:
                progress(1)
    return {"rows": rows, "metrics": summarize(rows)}


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means per ``heuristic/policy`` over the streams, and the banked reward relative to the best."""
    keys = sorted({(r["heuristic"], r["policy"]) for r in rows})
    best = max(
        (statistics.fmean(r["banked"] for r in rows if (r["heuristic"], r["policy"]) == k) for k in keys), default=0
    )
    out: dict[str, Any] = {}
    for k in keys:
        rs = [r for r in rows if (r["heuristic"], r["policy"]) == k]
        waits = [r["mean_wait_s"] for r in rs if r["mean_wait_s"] is not None]
        p90 = [r["p90_wait_s"] for r in rs if r["p90_wait_s"] is not None]
        banked = statistics.fmean(r["banked"] for r in rs)
        out[f"{k[0]}/{k[1]}"] = {
            "runs": len(rs),
            "all_ok": all(r["ok"] for r in rs),
            "banked": round(banked, 4),
            "banked_vs_best": round(banked / best, 4) if best else None,
            "done": round(statistics.fmean(r["done"] for r in rs), 2),
            "undone": round(statistics.fmean(r["undone"] for r in rs), 2),
            "mean_wait_s": round(statistics.fmean(waits), 4) if waits else None,
            "p90_wait_s": round(statistics.fmean(p90), 4) if p90 else None,
            "churn_per_event": round(statistics.fmean(r["churn_per_event"] for r in rs), 4),
            "messages_per_event": round(statistics.fmean(r["messages_per_event"] for r in rs), 1),
            "bytes_per_event": round(statistics.fmean(r["bytes_per_event"] for r in rs), 1),
        }
    return out


def plot_live_drive(data: dict[str, Any], out: Path, name: str = "live_drive", where: str = "in process") -> list[Path]:
    """``NAME.png``: reward banked over (simulated) time, task waits and churn, per heuristic/policy."""
    plt = pyplot()
    if plt is None:
        return []
    metrics, rows = data["metrics"], data["rows"]
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(15, 4.2))
    x = np.linspace(0, max(r["t_end_s"] for r in rows), 4 * GRID)  # simulated seconds, every run on one axis
    for key in metrics:
        h, p = key.split("/", 1)
        runs = [r for r in rows if r["heuristic"] == h and r["policy"] == p]
        curves = [np.interp(x, np.linspace(0, r["t_end_s"], GRID), r["curve"]) for r in runs]
        a.plot(x, np.mean(curves, axis=0), label=key)
    a.set_xlabel("simulated time (s)" if where == "in process" else "time (s)")
    a.set_ylabel("reward banked (mean over streams)")
    a.set_title("reward banked over time")
    a.legend(fontsize=7)
    names = list(metrics)
    b.bar(names, [metrics[k]["mean_wait_s"] or 0 for k in names], color="tab:green", label="mean")
    b.scatter(names, [metrics[k]["p90_wait_s"] or 0 for k in names], color="black", marker="_", s=200, label="p90")
    b.set_ylabel("task wait: arrival to done (s)")
    b.set_title("task waits")
    b.legend(fontsize=7)
    c.bar(names, [metrics[k]["churn_per_event"] for k in names], color="tab:orange")
    c.set_ylabel("tasks that changed owner per event")
    c.set_title("churn")
    for ax in (b, c):
        ax.tick_params(axis="x", rotation=45, labelsize=7)
    fig.suptitle(f"robots drive while tasks arrive ({where})")
    fig.tight_layout()
    return [save_png(fig, out / f"{name}.png")]
