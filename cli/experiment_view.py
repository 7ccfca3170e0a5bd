"""Rich tables of the experiments' results (``aicbba experiment fig3|fig4|fig5|optimality|reference|live``),
printed instead of raw JSON when ``--json`` is not given. Each fits in 80 columns."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text

HEURISTICS = ("H1", "H2", "H3", "H4")


def _fig3(m: dict[str, Any]) -> Table:
    t = Table(title="Figure 3: predicted vs real score")
    for col in ("heuristic", "Pearson r", "R^2", "picked"):
        t.add_column(col, justify="left" if col == "heuristic" else "right")
    for h in HEURISTICS:
        t.add_row(h, f"{m['pearson'][h]:.4f}", f"{m['r2'][h]:.4f}", str(m["picked"][h]))
    t.caption = " · ".join(
        [
            f"selection accuracy {m['selection_accuracy']:.1%}",
            f"AI-CBBA / oracle {m['ai_over_oracle']:.4f}",
            f"best fixed {m['best_fixed']}",
        ]
    )
    return t


def _fig4(m: dict[str, Any]) -> Table:
    t = Table(title=f"Figure 4: mean score over {m['n']} unseen scenarios")
    for col in ("series", "mean score", "/ real best"):
        t.add_column(col, justify="left" if col == "series" else "right")
    t.add_row("AI-CBBA", f"{m['ai_mean']:.2f}", f"{m['ai_over_best']:.4f}")
    t.add_row("CBBA (H1)", f"{m['cbba_h1_mean']:.2f}", f"{m['h1_over_best']:.4f}")
    t.add_row("real best (oracle)", f"{m['real_best_mean']:.2f}", "1.0000")
    return t


def _fig5(m: dict[str, Any], rows: list[dict[str, Any]]) -> Table:
    algs = list(m["mean_over_task_counts"])
    t = Table(title=f"Figure 5: average distance\n{m['n_agents']} agents, {m['seeds']} seeds per point")
    t.add_column("tasks", justify="right")
    for a in algs:
        t.add_column(a, justify="right")
    for n in m["tasks"]:
        by = {r["algorithm"]: r for r in rows if r["tasks"] == n}
        t.add_row(str(n), *(f"{by[a]['average_distance']:.1f}" for a in algs))
    t.caption = "mean score: " + ", ".join(f"{a} {v['score']:.1f}" for a, v in m["mean_over_task_counts"].items())
    return t


def _optimality(m: dict[str, Any]) -> Table:
    t = Table(title="Mean score / exact optimum, small scenarios")
    for col in ("family", "n", "exact mean", "ai-cbba", "cbba H1", "oracle"):
        t.add_column(col, justify="left" if col == "family" else "right")
    for fam, v in m.items():
        t.add_row(
            fam,
            str(v["n"]),
            f"{v['exact_mean']:.1f}",
            f"{v['ai_cbba_ratio']:.4f}",
            f"{v['cbba_h1_ratio']:.4f}",
            f"{v['oracle_ratio']:.4f}",
        )
    return t


def _reference(m: dict[str, Any]) -> Table:
    t = Table(title="Score / PyVRP's: median (min)")
    for col in ("size family", "n", "cbba H1", "ai-cbba", "+ improve"):
        t.add_column(col, justify="left" if col == "size family" else "right")
    for group, v in m.items():
        cells = [f"{v[k]['median']:.3f} ({v[k]['min']:.3f})" for k in ("cbba_h1", "ai_cbba", "ai_cbba_improve")]
        t.add_row(group, str(v["n"]), *cells)
    return t


def _live(m: dict[str, Any]) -> Table:
    t = Table(title="Replan policies on task-event streams (in process)")
    cols = ("policy", "events", "ok", "churn", "churn/full", "score/full (min)", "rounds", "msgs")
    for col in cols:
        t.add_column(col, justify="left" if col == "policy" else "right")
    for p, v in m.items():
        ratio = "-" if v["churn_vs_full"] is None else f"{v['churn_vs_full']:.3f}"
        score = f"{v['mean_score_vs_full']:.4f} ({v['min_score_vs_full']:.4f})"
        row = [p, str(v["events"]), "yes" if v["all_ok"] else "NO", f"{v['mean_churn']:.2f}", ratio, score]
        t.add_row(*row, f"{v['mean_rounds']:.1f}", f"{v['mean_messages']:.0f}")
    return t


def _live_drive(m: dict[str, Any]) -> Table:
    t = Table(title="Robots drive while tasks arrive (in process)")
    cols = ("run", "ok", "banked", "/best", "done", "open", "wait", "p90", "churn", "msgs")
    for col in cols:
        t.add_column(col, justify="left" if col == "run" else "right", no_wrap=True)
    t.caption = "run: heuristic/policy; banked reward (and over the best run's); tasks done, never done; wait s"

    def num(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    for k, v in m.items():
        t.add_row(
            k,
            "yes" if v["all_ok"] else "NO",
            f"{v['banked']:.1f}",
            num(v["banked_vs_best"], ".3f"),
            f"{v['done']:.1f}",
            f"{v['undone']:.1f}",
            num(v["mean_wait_s"], ".2f"),
            num(v["p90_wait_s"], ".2f"),
            f"{v['churn_per_event']:.2f}",
            f"{v['messages_per_event']:.0f}",
        )
    return t


VIEWS: dict[str, Callable[[dict[str, Any]], Table]] = {
    "fig3": lambda d: _fig3(d["metrics"]),
    "fig4": lambda d: _fig4(d["metrics"]),
    "fig5": lambda d: _fig5(d["metrics"], d["rows"]),
    "optimality": lambda d: _optimality(d["metrics"]),
    "reference": lambda d: _reference(d["metrics"]),
    "live": lambda d: _live(d["metrics"]),
    "live_drive": lambda d: _live_drive(d["metrics"]),
    "live_swarm": lambda d: _live_drive(d["metrics"]),
}


def experiment_table(name: str, data: dict[str, Any]) -> Group:
    """The table of experiment ``name`` (fig3, fig4, fig5, optimality) from its data, its caption
    as plain lines under it (a caption narrower than its text would wrap mid-phrase)."""
    table = VIEWS[name](data)
    caption, table.caption = table.caption, None
    return Group(table, Text(str(caption))) if caption else Group(table)
