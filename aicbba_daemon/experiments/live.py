"""``aicbba experiment live``: replan policies on streams of task events, in process (docs/live.md).

Each stream is a seeded scenario run to convergence, then ``events`` task events (each adds one
task at a random place, reward 10-60; every fourth also cancels a random current task), applied
by :class:`~aicbba_daemon.sim.live.LiveSimulation` (the daemons' session code) under each replan
policy on the same stream. Per event: churn (tasks present before and after whose owner changed,
the event's own tasks aside), the allocation's score after it, rounds and messages to agreement,
and whether it converged conflict-free and feasible (``sim/check.py``). Per policy: the mean churn
per event and its ratio to ``full``'s, the mean score over the events as a fraction of ``full``'s
on the same streams, rounds and messages per event.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.generate import generate
from ..core.model import Task
from ..core.scoring import evaluate
from ..sim.check import component_problems
from ..sim.live import LiveSimulation
from ..sim.simulator import SimConfig
from .plot import pyplot, save_png

POLICIES = ("keep", "last:1", "last:2", "full")


def stream(seed: int, task_ids: Sequence[str], events: int) -> list[tuple[list[Task], list[str]]]:
    """``events`` seeded events: one new task each, and every fourth a cancel of a current task."""
    rng = np.random.default_rng([seed, 0x11FE])
    alive, out = list(task_ids), []
    for k in range(events):
        add = [Task(f"e{k}", tuple(float(x) for x in rng.uniform(0, 100, 2)), float(rng.uniform(10, 60)))]
        cancel = [alive[int(rng.integers(len(alive)))]] if k % 4 == 3 and alive else []
        alive = [t for t in alive if t not in cancel] + [add[0].id]
        out.append((add, cancel))
    return out


def live_data(
    n: int,
    m: int,
    streams: int,
    events: int,
    seed: int = 0,
    family: str = "uniform",
    heuristic: str = "H2",
    policies: Sequence[str] = POLICIES,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Rows per stream, policy and event; metrics per policy (see the module doc)."""
    rows: list[dict[str, Any]] = []
    for s in range(streams):
        scn = generate(family, n, m, seed=seed + s)
        evs = stream(seed + s, scn.task_ids, events)
        for policy in policies:
            live = LiveSimulation(scn, heuristic, SimConfig(seed=seed + s), policy=policy)
            for k, (add, cancel) in enumerate(evs):
                ev = live.apply(add, cancel)
                out = ev.outcome
                rows.append(
                    {
                        "stream": s,
                        "policy": policy,
                        "event": k,
                        "churn": len(ev.churn),
                        "score": round(evaluate(ev.scenario.problem, out.paths).score, 6),
                        "rounds": out.rounds,
                        "messages": out.messages_sent,
                        "assigned": sum(len(p) for p in out.paths),
                        "ok": bool(out.converged and not component_problems(ev.scenario.problem, out)),
                    }
                )
            if progress:
                progress(1)
    return {"rows": rows, "metrics": summarize(rows, policies)}


def summarize(rows: list[dict[str, Any]], policies: Sequence[str]) -> dict[str, Any]:
    """Per policy: mean churn, rounds and messages per event, churn and score relative to ``full``."""
    by = {p: [r for r in rows if r["policy"] == p] for p in policies}
    full_churn = statistics.fmean(r["churn"] for r in by["full"]) if by.get("full") else None
    full_score = {(r["stream"], r["event"]): r["score"] for r in by.get("full", [])}
    out: dict[str, Any] = {}
    for p, rs in by.items():
        churn = statistics.fmean(r["churn"] for r in rs)
        ratios = [
            r["score"] / full_score[(r["stream"], r["event"])] for r in rs if full_score.get((r["stream"], r["event"]))
        ]
        out[p] = {
            "events": len(rs),
            "all_ok": all(r["ok"] for r in rs),
            "mean_churn": round(churn, 4),
            "churn_vs_full": round(churn / full_churn, 4) if full_churn else None,
            "mean_score_vs_full": round(statistics.fmean(ratios), 4) if ratios else None,
            "min_score_vs_full": round(min(ratios), 4) if ratios else None,
            "mean_rounds": round(statistics.fmean(r["rounds"] for r in rs), 2),
            "mean_messages": round(statistics.fmean(r["messages"] for r in rs), 1),
        }
    return out


def plot_live(data: dict[str, Any], out: Path) -> list[Path]:
    """``live.png``: churn per event and score relative to ``full``, per policy."""
    plt = pyplot()
    if plt is None:
        return []
    metrics = data["metrics"]
    names = list(metrics)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.bar(names, [metrics[p]["mean_churn"] for p in names], color="tab:orange")
    a.set_ylabel("tasks that changed owner per event")
    a.set_title("churn")
    b.bar(names, [metrics[p]["mean_score_vs_full"] or 0 for p in names], color="tab:blue")
    b.set_ylim(min(0.9, *(metrics[p]["min_score_vs_full"] or 1 for p in names)), 1.02)
    b.set_ylabel("allocation score / full's (mean over events)")
    b.set_title("score")
    fig.suptitle("replan policies on task-event streams (in process)")
    fig.tight_layout()
    return [save_png(fig, out / "live.png")]
