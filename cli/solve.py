"""``aicbba solve``: in-process allocation of a scenario file with any algorithm."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from aicbba_daemon.algorithms.solve import ALGORITHMS, solve
from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.core.generate import default_scenario_path
from aicbba_daemon.core.heuristics import HEURISTICS

from .common import die, option_error, err, load_or_die, out, result_table, summary_line, to_json, write_atomic


def solve_command(
    file: Annotated[Optional[Path], typer.Argument(help="Scenario JSON file (default: the bundled default scenario).")] = None,
    algorithm: Annotated[str, typer.Option("--algorithm", "-a", help=f"One of: {', '.join(ALGORITHMS)}.")] = "cbba",
    heuristic: Annotated[str, typer.Option("--heuristic", "-H", help=f"{', '.join(HEURISTICS)} or auto (= ai-cbba).")] = "H1",
    topology: Annotated[str, typer.Option(help="full, ring, line, star or geometric:RANGE (simulated network).")] = "full",
    drop: Annotated[float, typer.Option(help="Message drop probability in [0, 1).")] = 0.0,
    delay: Annotated[int, typer.Option(help="Max extra delay of a message, in rounds.")] = 0,
    seed: Annotated[int, typer.Option(help="Seed of the simulated network's faults.")] = 0,
    max_rounds: Annotated[Optional[int], typer.Option(help="Round cap (default: from the problem size).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result JSON instead of the table.")] = False,
    out_file: Annotated[Optional[Path], typer.Option("--out", "-o", help="Also write the result JSON here.")] = None,
) -> None:
    """Allocate the scenario's tasks in-process and print who does what (or the result JSON)."""
    if heuristic not in HEURISTICS + ("auto",):
        die(f"--heuristic: unknown '{heuristic}' (choose from {', '.join(HEURISTICS)}, auto)")
    if algorithm not in ALGORITHMS:
        die(f"--algorithm: unknown '{algorithm}' (choose from {', '.join(ALGORITHMS)})")
    scn = load_or_die(file or default_scenario_path())
    try:
        result = solve(scn, algorithm, heuristic, topology=topology, drop=drop, delay=delay, seed=seed,
                       max_rounds=max_rounds)
    except ScenarioError as exc:
        die(str(exc))
    except ValueError as exc:
        die(option_error(exc))
    text = to_json(result)
    if out_file is not None:
        write_atomic(out_file, text + "\n")
    if json_out:
        typer.echo(text)
        return
    out.print(result_table(scn, result))
    out.print(summary_line(scn, result))
    if not result.get("metrics", {}).get("connected", True):
        err.print("[yellow]warning:[/yellow] the communication graph is disconnected; components: "
                  f"{result.get('components')}")
    if "predictions" in result:
        preds = ", ".join(f"{h} {v:.1f}" for h, v in result["predictions"].items())
        out.print(f"ai-cbba chose {result['heuristic']} (predicted scores: {preds})")
