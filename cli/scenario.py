"""``aicbba scenario generate|validate``: seeded scenario families and file validation."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from aicbba_daemon.core.generate import FAMILIES, generate

from .common import die, option_error, load_or_die, out, to_json, write_atomic

app = typer.Typer(help="Generate and validate scenario files.", no_args_is_help=True)


@app.command("generate")
def generate_command(
    agents: Annotated[int, typer.Option("--agents", "-n", help="Number of agents.")] = 4,
    tasks: Annotated[int, typer.Option("--tasks", "-m", help="Number of tasks.")] = 12,
    seed: Annotated[int, typer.Option(help="Seed: the same seed gives the same scenario.")] = 0,
    family: Annotated[str, typer.Option(help=f"One of: {', '.join(FAMILIES)}.")] = "uniform",
    dim: Annotated[int, typer.Option(help="2 or 3 dimensions.")] = 2,
    name: Annotated[Optional[str], typer.Option(help="Scenario name (default from family, size, seed).")] = None,
    output: Annotated[Optional[Path], typer.Option("--output", "-o", "--out", help="Write here (default: stdout).")] = None,
) -> None:
    """Write a seeded scenario of a family (uniform, clustered, depot, tight, loose, hetero)."""
    if family not in FAMILIES:
        die(f"--family: unknown '{family}' (choose from {', '.join(FAMILIES)})")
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
    file: Annotated[Path, typer.Argument(help="Scenario JSON file.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON summary.")] = False,
) -> None:
    """Check a scenario file against the contract; exit 2 with the offending field if it is malformed."""
    scn = load_or_die(file)
    info = {"file": str(file), "valid": True, "name": scn.name, "agents": scn.n_agents, "tasks": scn.n_tasks,
            "dim": scn.dim}
    if json_out:
        typer.echo(to_json(info))
    else:
        out.print(f"[green]valid[/green] {file}: '{scn.name}', {scn.n_agents} agents, {scn.n_tasks} tasks, {scn.dim}-D")
