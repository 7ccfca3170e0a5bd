"""``aicbba scenario generate|validate``: seeded scenario families and file validation."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from aicbba_daemon.core.catalog import FAMILIES
from aicbba_daemon.core.errors import ScenarioError

from .common import check_out_file, die, load_or_die, option_error, out, scenario_error, to_json, write_atomic

app = typer.Typer(help="Generate and validate scenario files.", no_args_is_help=True)


@app.command("generate")
def generate_command(
    agents: Annotated[int, typer.Option("--agents", "-n", help="Number of agents.")] = 4,
    tasks: Annotated[int, typer.Option("--tasks", "-m", help="Number of tasks.")] = 12,
    seed: Annotated[int, typer.Option(help="Seed: the same seed gives the same scenario.")] = 0,
    family: Annotated[str, typer.Option(help=f"One of: {', '.join(FAMILIES)}.")] = "uniform",
    dim: Annotated[int, typer.Option(help="2 or 3 dimensions.")] = 2,
    name: Annotated[str | None, typer.Option(help="Scenario name (default from family, size, seed).")] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", "--out", help="Write here (default: stdout).")
    ] = None,
) -> None:
    """Write a seeded scenario of a family (uniform, clustered, depot, tight, loose, hetero)."""
    if family not in FAMILIES:
        die(f"--family: unknown '{family}' (choose from {', '.join(FAMILIES)})")
    if name is not None and not name.strip():
        die("--name: must be a non-empty name")
    check_out_file(output, "--output")
    from aicbba_daemon.core.generate import generate

    try:
        scn = generate(family, agents, tasks, seed, dim=dim, name=name)
    except ValueError as exc:
        die(option_error(exc, {"n_agents": "--agents", "n_tasks": "--tasks", "family": "--family"}))
    text = scn.dumps() + "\n"
    if output is None:
        typer.echo(text, nl=False)
    else:
        write_atomic(output, text, option="--output")
        typer.echo(f"wrote {output}: {scn.n_agents} agents, {scn.n_tasks} tasks ({family}, seed {seed})", err=True)


@app.command("validate")
def validate_command(
    file: Annotated[Path, typer.Argument(help="Scenario JSON file, - for stdin.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON summary (also for an invalid file).")] = False,
) -> None:
    """Check a scenario file against the contract; exit 2 with the offending field if it is malformed."""
    if not json_out:
        scn = load_or_die(file)
        out.print(f"[green]valid[/green] {file}: '{scn.name}', {scn.n_agents} agents, {scn.n_tasks} tasks, {scn.dim}-D")
        return
    from aicbba_daemon.core.validate import load_scenario, loads_scenario, scenario_warnings

    try:
        scn = loads_scenario(sys.stdin.read()) if str(file) == "-" else load_scenario(file)
    except ScenarioError as exc:
        typer.echo(to_json({"file": str(file), "valid": False, "field": exc.field, "error": exc.problem}))
        die(scenario_error(file, exc))
    warnings = scenario_warnings(scn)
    for line in warnings:
        typer.echo(f"warning: {line}", err=True)
    typer.echo(
        to_json(
            {
                "file": str(file),
                "valid": True,
                "name": scn.name,
                "agents": scn.n_agents,
                "tasks": scn.n_tasks,
                "dim": scn.dim,
                "warnings": warnings,
            }
        )
    )
