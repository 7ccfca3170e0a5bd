"""``aicbba solve``: in-process allocation of a scenario file with any algorithm.

The exit code is the result's verdict (``core.verdict``): 0 ok, 1 not converged, conflicting or
infeasible, 3 converged per component on a disconnected topology, 2 bad input. Flags that the
chosen algorithm would not use are refused (exit 2), never silently ignored.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from aicbba_daemon.core.catalog import ALGORITHMS, HEURISTICS, IMPROVABLE, default_scenario_path
from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.core.verdict import EXIT_NOT_WRITTEN, exit_code

from .common import (
    check_out_file,
    die,
    err,
    load_or_die,
    option_error,
    out,
    result_not_written,
    result_table,
    summary_line,
    to_json,
    write_result,
)
from .plotting import PlotFile, check_plot_file, report_map, write_map

#: Algorithms run on the simulated network (the others are centralised and take no network flag).
SIMULATED = ("cbba", "ai-cbba", "oracle", "icba")
#: Algorithms that bid with the one heuristic given by ``-H``.
FIXED_HEURISTIC = ("cbba", "icba", "greedy")
NETWORK_FLAGS = {
    "topology": "--topology",
    "drop": "--drop",
    "delay": "--delay",
    "seed": "--seed",
    "max_rounds": "--max-rounds",
}


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether the user set option ``name`` (on the command line or from the environment)."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")


def check_flags(
    ctx: typer.Context,
    algorithm: str,
    heuristic: str,
    weights: Path | None,
    time_limit: float | None = None,
    improve: bool | None = None,
) -> str:
    """Exit 2 naming the flags that ``algorithm`` would ignore; return the algorithm to run."""
    if heuristic == "auto":
        if algorithm not in ("cbba", "ai-cbba"):
            die(f"-H/--heuristic auto: only with -a cbba or ai-cbba (-a {algorithm} does not select a heuristic)")
        algorithm = "ai-cbba"
    elif _given(ctx, "heuristic") and algorithm not in FIXED_HEURISTIC:
        why = {
            "ai-cbba": "picks the heuristic itself (use -a cbba -H H2 for a fixed one)",
            "oracle": "runs every heuristic and keeps the best",
        }.get(algorithm, "uses no bidding heuristic")
        die(f"-H/--heuristic {heuristic}: -a {algorithm} {why}")
    if algorithm not in SIMULATED:
        given = [flag for name, flag in NETWORK_FLAGS.items() if _given(ctx, name)]
        if given:
            die(
                f"{'/'.join(given)}: -a {algorithm} is centralised (no simulated network); network flags "
                f"apply to {', '.join(SIMULATED)}"
            )
    if weights is not None and algorithm != "ai-cbba":
        die(f"--weights: only with -a ai-cbba (-a {algorithm} uses no learned selector)")
    if time_limit is not None:
        if algorithm != "pyvrp":
            die(f"--time-limit: only with -a pyvrp (-a {algorithm} runs to its end)")
        if not (0 < time_limit < float("inf")):
            die(f"--time-limit: must be a positive number of seconds (got {time_limit})")
    if improve is not None and algorithm not in IMPROVABLE:
        flag = "--improve" if improve else "--no-improve"
        die(f"{flag}: only with -a {' or '.join(IMPROVABLE)} (-a {algorithm} has no improvement phase)")
    return algorithm


def _load_weights(weights: Path | None) -> Any:
    if weights is None:
        return None
    from aicbba_daemon.learned.gcn import WeightsError, load_weights

    try:
        return load_weights(weights)
    except WeightsError as exc:
        die(f"--weights: {str(exc).split(': ', 1)[-1]}")


def solve_command(
    ctx: typer.Context,
    file: Annotated[
        Path | None, typer.Argument(help="Scenario JSON file, - for stdin (default: the bundled default scenario).")
    ] = None,
    algorithm: Annotated[str, typer.Option("--algorithm", "-a", help=f"One of: {', '.join(ALGORITHMS)}.")] = "cbba",
    heuristic: Annotated[
        str,
        typer.Option(
            "--heuristic", "-H", help=f"{', '.join(HEURISTICS)} or auto (= ai-cbba); for cbba, icba and greedy."
        ),
    ] = "H1",
    topology: Annotated[
        str, typer.Option(help="full, ring, line, star or geometric:RANGE (simulated network).")
    ] = "full",
    drop: Annotated[float, typer.Option(help="Message drop probability in [0, 1).")] = 0.0,
    delay: Annotated[int, typer.Option(help="Max extra delay of a message, in rounds.")] = 0,
    seed: Annotated[int, typer.Option(help="Seed of the simulated network's faults.")] = 0,
    max_rounds: Annotated[int | None, typer.Option(help="Round cap (default: from the problem size).")] = None,
    weights: Annotated[
        Path | None,
        typer.Option("--weights", "-w", help="Selector weights (.npz) for ai-cbba (default: the shipped ones)."),
    ] = None,
    time_limit: Annotated[
        float | None, typer.Option(help="Search time of -a pyvrp, in seconds (default 2).", show_default=False)
    ] = None,
    improve: Annotated[
        bool | None,
        typer.Option(
            "--improve/--no-improve",
            help="Improvement phase after consensus (cbba, ai-cbba; default on); --no-improve: the paper's plain CBBA.",
            show_default=False,
        ),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result JSON instead of the table.")] = False,
    out_file: Annotated[Path | None, typer.Option("--out", "-o", help="Also write the result JSON here.")] = None,
    plot: PlotFile = None,
) -> None:
    """Allocate the scenario's tasks in-process and print who does what (or the result JSON)."""
    if heuristic not in HEURISTICS + ("auto",):
        die(f"--heuristic: unknown '{heuristic}' (choose from {', '.join(HEURISTICS)}, auto)")
    if algorithm not in ALGORITHMS:
        die(f"--algorithm: unknown '{algorithm}' (choose from {', '.join(ALGORITHMS)})")
    algorithm = check_flags(ctx, algorithm, heuristic, weights, time_limit, improve)
    check_out_file(out_file)
    check_plot_file(plot)
    w = _load_weights(weights)
    scn = load_or_die(file or default_scenario_path())
    from aicbba_daemon.sim.simulator import SimConfig
    from aicbba_daemon.solve import solve

    try:
        network = SimConfig(topology=topology, drop=drop, delay=delay, seed=seed, max_rounds=max_rounds)
        h = heuristic if algorithm in FIXED_HEURISTIC else "auto"
        phase = algorithm in IMPROVABLE and improve is not False
        result = solve(scn, algorithm, h, network=network, weights=w, time_limit=time_limit, improve=phase).to_json()
    except ScenarioError as exc:
        die(str(exc))
    except ValueError as exc:
        die(option_error(exc))
    text = to_json(result)
    problem = write_result(out_file, text + "\n") if out_file is not None else None
    plot_problem = write_map(plot, scn, result)
    if json_out:
        typer.echo(text)
    else:
        out.print(result_table(scn, result))
        out.print(summary_line(scn, result))
        if "predictions" in result:
            preds = ", ".join(f"{h} {v:.1f}" for h, v in result["predictions"].items())
            out.print(f"ai-cbba chose {result['heuristic']} (predicted scores: {preds})")
        improve_line(result)
    _verdict_line(result)
    map_failed = report_map(plot, plot_problem)
    if problem is not None:
        result_not_written(problem, text, printed=json_out)
    if map_failed:
        raise typer.Exit(EXIT_NOT_WRITTEN)
    raise typer.Exit(exit_code(result))


def improve_line(result: dict[str, Any]) -> None:
    phase = result["metrics"].get("improve")
    if phase is None:
        return
    if "skipped" in phase:
        out.print(f"improvement phase skipped: {phase['skipped']}")
        return
    moves = ", ".join(f"{n} {k}" for k, n in phase["moves"].items() if n)
    out.print(
        f"improvement phase: score {phase['score_before']:.2f} -> {phase['score_after']:.2f} "
        f"({moves or 'no move'}; {phase['rounds']} rounds, {phase['messages_sent']} messages)",
        soft_wrap=True,
    )


def _verdict_line(result: dict[str, Any]) -> None:
    """One line on stderr when the verdict is not ok (always, also with ``--json``)."""
    v = result["verdict"]
    if v["ok"]:
        return
    comps = f"; components: {result['components']}" if result.get("components") else ""
    label = "warning" if v["exit_code"] == 3 else "error"
    err.print(
        f"{label}: verdict: {'; '.join(v['reasons'])}{comps} (exit {v['exit_code']})",
        soft_wrap=True,
        markup=False,
        highlight=False,
    )
