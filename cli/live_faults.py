"""``aicbba experiment live-faults``: live missions under faults on real swarms, each run checked
against the live rules (see :mod:`aicbba_daemon.experiments.live_campaign`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from .common import die, err, make_out_dir, out, to_json, write_atomic
from .faults import pick_classes


def _progress(row: dict[str, Any], done: int, total: int) -> None:
    mark = "[green]ok[/]" if row["ok"] else "[red]VIOLATED[/]"
    line = f"live {done}/{total}: {row['class']} seed {row['seed']}: {mark}, {row['done']} done"
    line += f", wall {row['wall_s']:.1f} s"
    if row["problems"]:
        line += f" \\[{escape(row['problems'])}]"
    err.print(line, soft_wrap=True, markup=True, highlight=False)


def summarize(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per class: runs, runs that kept every rule, and the slowest event agreement."""
    out_: dict[str, dict[str, Any]] = {}
    for cls in dict.fromkeys(r["class"] for r in rows):
        mine = [r for r in rows if r["class"] == cls]
        agree = sorted(a for r in mine for a in r["agree_s"] if a is not None)
        out_[cls] = {
            "runs": len(mine),
            "ok": sum(r["ok"] for r in mine),
            "events": sum(r["events"] for r in mine),
            "agree_median_s": agree[len(agree) // 2] if agree else None,
            "agree_max_s": agree[-1] if agree else None,
        }
        if any("split_views" in r for r in mine):  # how the partition showed (live_campaign._apart)
            out_[cls]["split_views"] = sum(r.get("split_views", 0) for r in mine)
            out_[cls]["both_sides"] = sum(r.get("both_sides", 0) for r in mine)
    return out_


def live_faults_command(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Directory for live_faults.json.")],
    runs: Annotated[int, typer.Option(help="Event schedules (seeds) per fault class.")] = 20,
    agents: Annotated[int, typer.Option(help="Agents per swarm (>= 2).")] = 4,
    tasks: Annotated[int, typer.Option(help="Tasks per scenario.")] = 12,
    seed: Annotated[int, typer.Option(help="Seed of the first run.")] = 0,
    classes: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated classes: drop, latency, kill, restart, join, leave, partition (default: all)."
        ),
    ] = None,
    timeout: Annotated[float, typer.Option(help="Seconds each event may take to agree.")] = 30.0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the per-class summary as JSON.")] = False,
) -> None:
    """Live campaign: task events while robots drive, under each fault class, on real swarms; every
    run's trace checked independently against the live rules (one holder, retired and done tasks
    never back, executing tasks never moved while their agent is live, final plans feasible from
    their reports; under a partition, per side until the heal); exit 1 if any run broke one."""
    from aicbba_daemon.experiments.live_campaign import CLASSES

    names = pick_classes(classes, CLASSES)
    if runs < 1 or tasks < 1:
        die("--runs/--tasks: must be >= 1")
    if agents < 2:
        die("--agents: the live classes need at least 2 agents")
    if seed < 0:
        die("--seed: must be >= 0")
    if not timeout > 0:
        die("--timeout: must be > 0")
    make_out_dir(out_dir)
    from aicbba_daemon.experiments.live_campaign import run_campaign

    rows = run_campaign(
        classes=names, runs=runs, agents=agents, tasks=tasks, seed=seed, timeout_s=timeout, on_row=_progress
    )
    summary = summarize(rows)
    config = {"classes": names, "runs": runs, "agents": agents, "tasks": tasks, "seed": seed, "timeout_s": timeout}
    ok = all(r["ok"] for r in rows)
    path = out_dir / "live_faults.json"
    write_atomic(path, json.dumps({"config": config, "all_ok": ok, "summary": summary, "rows": rows}, indent=2) + "\n")
    if json_out:
        typer.echo(to_json({"all_ok": ok, "summary": summary}))
    else:
        table = Table(title="live campaign", caption="ok: runs that kept every live rule; agree: event agreement")
        for col in ("class", "runs", "ok", "events", "agree p50 s", "agree max s"):
            table.add_column(col, justify="left" if col == "class" else "right")
        for cls, s in summary.items():
            p50, top = ("-" if s[k] is None else f"{s[k]:.3f}" for k in ("agree_median_s", "agree_max_s"))
            style = None if s["ok"] == s["runs"] else "red"
            table.add_row(cls, str(s["runs"]), f"{s['ok']}/{s['runs']}", str(s["events"]), p50, top, style=style)
        out.print(table)
        out.print(f"wrote {path}")
    if not ok:
        raise typer.Exit(1)
