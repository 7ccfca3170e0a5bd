"""``aicbba experiment faults``: the fault campaign (see :mod:`aicbba_daemon.experiments.campaign`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from .common import die, err, make_out_dir, out, to_json


def pick_classes(spec: str | None, known: Sequence[str]) -> list[str]:
    """The classes ``--classes`` names (all ``known`` ones without it), each once; one line, exit 2,
    for an empty list or an unknown class."""
    if spec is None:
        return list(known)
    names = [c.strip() for c in spec.split(",") if c.strip()]
    if not names:
        die("--classes: give at least one class")
    for c in names:
        if c not in known:
            die(f"--classes: unknown class '{c}' (known: {', '.join(known)})")
    return list(dict.fromkeys(names))


def _progress(row: dict[str, Any], done: int, total: int) -> None:
    mark = "[green]ok[/]" if row["verdict_right"] and row["check_passed"] else "[red]WRONG[/]"
    ttc = row["time_to_converge_s"]
    line = (
        f"faults {done}/{total}: {row['class']} seed {row['seed']}: exit {row['exit_code']} "
        f"(expected {row['expected']}) {mark}, converge {'-' if ttc is None else f'{ttc:.3f} s'}, "
        f"wall {row['wall_s']:.1f} s"
    )
    if row["problems"]:
        line += f" \\[{escape(row['problems'])}]"
    err.print(line, soft_wrap=True, markup=True, highlight=False)


def summary_table(summary: dict[str, dict[str, Any]]) -> Table:
    """The per-class summary as a rich table."""
    table = Table(
        title="fault campaign",
        caption="exp: expected exit; right: verdicts right; check: independent "
        "checks passed; p50/p90: time to converge",
    )
    for col in ("class", "runs", "exp", "exits", "right", "check", "p50 s", "p90 s"):
        table.add_column(col, justify="left" if col in ("class", "exits") else "right", no_wrap=True)
    for cls, s in summary.items():
        good = s["verdict_right"] == s["runs"] and s["checks_passed"] == s["runs"]
        style = None if good else "red"
        codes = " ".join(f"{k}:{n}" for k, n in s["exit_codes"].items())
        ttc = ["-" if s[k] is None else f"{s[k]:.3f}" for k in ("ttc_median_s", "ttc_p90_s")]
        table.add_row(
            cls,
            str(s["runs"]),
            str(s["expected"]),
            codes,
            f"{s['verdict_right']}/{s['runs']}",
            f"{s['checks_passed']}/{s['runs']}",
            *ttc,
            style=style,
        )
    return table


def faults_command(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Directory for faults.csv, faults.json, faults.png.")],
    runs: Annotated[int, typer.Option(help="Seeds per fault class (one fresh swarm each).")] = 20,
    agents: Annotated[int, typer.Option(help="Agents per swarm (>= 2).")] = 10,
    tasks: Annotated[int, typer.Option(help="Tasks per scenario.")] = 50,
    seed: Annotated[int, typer.Option(help="Seed of the first run (scenario, victims, groups, drops).")] = 0,
    classes: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated fault classes: drop, kill, kill-restart, hang-resume, partition-heal, "
            "clock-skew, hang, partition, insider, relay-router, relay-return, hang-lease (default: all)."
        ),
    ] = None,
    timeout: Annotated[float, typer.Option(help="Seconds each swarm may take to agree after its mission.")] = 40.0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the per-class summary as JSON.")] = False,
) -> None:
    """Fault campaign: every fault class on real swarms for many seeds, each result checked
    independently (conflict-free, feasible, score recomputed, live agents agreed) and its verdict
    against the class's expected exit code; exit 1 if any verdict is wrong or any check fails."""
    from aicbba_daemon.experiments.campaign import CLASSES

    names = pick_classes(classes, CLASSES)
    if runs < 1 or tasks < 1:
        die("--runs/--tasks: must be >= 1")
    if agents < 2:
        die("--agents: the fault classes need at least 2 agents")
    if seed < 0:
        die("--seed: must be >= 0")
    if not timeout > 0:
        die("--timeout: must be > 0")
    make_out_dir(out_dir)
    from aicbba_daemon.experiments.campaign import all_right, run_campaign, summarize, write_outputs

    rows = run_campaign(
        classes=names, runs=runs, agents=agents, tasks=tasks, seed=seed, timeout_s=timeout, on_row=_progress
    )
    config = {"classes": names, "runs": runs, "agents": agents, "tasks": tasks, "seed": seed, "timeout_s": timeout}
    files = write_outputs(rows, out_dir, config)
    summary = summarize(rows)
    if json_out:
        typer.echo(to_json({"all_right": all_right(rows), "summary": summary}))
    else:
        out.print(summary_table(summary))
        out.print("wrote " + ", ".join(str(f) for f in files))
    if any(r["exit_code"] == 130 for r in rows):
        raise typer.Exit(130)
    if not all_right(rows):
        raise typer.Exit(1)
