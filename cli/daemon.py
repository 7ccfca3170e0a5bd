"""``aicbba agent``, ``aicbba router``, ``aicbba swarm run`` and ``aicbba experiment table2``.

The agent and router take zenoh's own flags (``-m -e -l -c --no-multicast-scouting --cfg``) with
zenoh's precedence. The commands parse and delegate to :mod:`aicbba_daemon.daemon`.
``python -m aicbba_cli.daemon ...`` runs them without the main console script (the orchestrator spawns
agents that way).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, Any

import typer

from .common import (
    die,
    err,
    interrupt_on_signals,
    out,
    result_not_written,
    result_table,
    summary_line,
    to_json,
    write_result,
)
from .live import status_command
from .plotting import PlotFile, check_plot_file, report_map, write_map
from .robot_flags import Capability, Capacity, Describe, Drive, End, Energy, Epd, Events, Improve, Start
from .zenoh_flags import Cfg, Connect, Listen, Mode, NoScout, Verbose, ZConfig, zenoh_flags


def _stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT (the loops poll it and close their sessions)."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def _logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        stream=sys.stderr,
        format="%(asctime)s %(name)s: %(message)s",
    )


def agent_command(
    id: Annotated[str | None, typer.Option("--id", help="This agent's id in the scenario (e.g. a0).")] = None,
    swarm: Annotated[str | None, typer.Option(help="Swarm name: the key prefix aicbba/NAME/.")] = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
    settings: Annotated[Path | None, typer.Option(help="Agent TOML settings file (flags override it).")] = None,
    drop: Annotated[float | None, typer.Option(help="Override: drop probability of received bids.")] = None,
    latency_ms: Annotated[float | None, typer.Option(help="Override: added latency (ms).")] = None,
    jitter_ms: Annotated[float | None, typer.Option(help="Override: latency jitter (ms).")] = None,
    duplicate: Annotated[float | None, typer.Option(help="Override: duplicate probability.")] = None,
    seed: Annotated[int | None, typer.Option(help="Override: seed of this receiver's fault injection.")] = None,
    once: Annotated[bool, typer.Option("--once", help="Exit after the first final assignment.")] = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print its own path: a JSON line per final assignment.")
    ] = False,
    verbose: Verbose = False,
    describe: Describe = None,
    start: Start = None,
    end: End = None,
    energy: Energy = None,
    energy_per_distance: Epd = None,
    capacity: Capacity = None,
    capability: Capability = None,
) -> None:
    """Run one agent daemon: join the swarm, take missions, bid, settle (client to a router by default).

    With its robot's description (--describe or --start ...), it joins a live mission it is not in."""
    from aicbba_daemon.daemon.config import load_agent_settings, merge_agent_config, robot_description
    from aicbba_daemon.daemon.entry import run_agent

    try:
        robot = robot_description(describe, start, end, energy, energy_per_distance, capacity, capability)
        file_settings = load_agent_settings(settings) if settings else {}
        faults = {"drop": drop, "latency_ms": latency_ms, "jitter_ms": jitter_ms, "duplicate": duplicate, "seed": seed}
        conf = merge_agent_config(
            file_settings,
            {
                "id": id,
                "swarm": swarm,
                "once": once or None,
                "verbose": verbose or None,
                "faults": faults,
                "zenoh": zenoh_flags(mode, connect, listen, config, no_multicast_scouting, cfg),
                "describe": robot,
            },
        )
    except ValueError as exc:
        from .swarm_checks import agent_flag_error

        die(
            agent_flag_error(
                exc,
                {"drop": drop, "latency_ms": latency_ms, "jitter_ms": jitter_ms, "duplicate": duplicate, "seed": seed},
            )
        )
    code = run_agent(conf, json_out)
    if code:
        raise typer.Exit(code)


def router_command(
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
    verbose: Verbose = False,
) -> None:
    """Run a Zenoh router (a Python session in router mode; default listen tcp/0.0.0.0:7447)."""
    from aicbba_daemon.daemon.router import serve_router
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions

    from .swarm_checks import check_router_mode, without_source_paths

    check_router_mode(mode)
    try:
        opts = ZenohOptions(
            **{
                k: v
                for k, v in zenoh_flags(mode, connect, listen, config, no_multicast_scouting, cfg).items()
                if v is not None
            }
        )
    except ValueError as exc:
        die(str(exc))
    _logging(True)
    try:
        serve_router(opts, _stop_on_signals())
    except ValueError as exc:
        die(str(exc))
    except ConnectionError as exc:
        die(without_source_paths(str(exc)), code=1)


swarm_app = typer.Typer(help="Swarms of agent processes over Zenoh.", no_args_is_help=True)
swarm_app.command("status")(status_command)


@swarm_app.command("run")
def swarm_run(
    ctx: typer.Context,
    file: Annotated[Path | None, typer.Argument(help="Scenario JSON (default: the bundled one).")] = None,
    agents: Annotated[int | None, typer.Option(help="Without FILE: generate a uniform scenario with N agents.")] = None,
    tasks: Annotated[int | None, typer.Option(help="Without FILE: ... and M tasks.")] = None,
    algorithm: Annotated[str, typer.Option("--algorithm", "-a", help="cbba or ai-cbba.")] = "cbba",
    heuristic: Annotated[str, typer.Option("--heuristic", "-H", help="H1..H4 or auto (= ai-cbba).")] = "H1",
    improve: Improve = True,
    drop: Annotated[float, typer.Option(help="Drop probability of each bid on each link, in [0, 1).")] = 0.0,
    latency_ms: Annotated[float, typer.Option(help="Added latency per message (ms).")] = 0.0,
    jitter_ms: Annotated[float, typer.Option(help="Latency jitter, uniform +-J (ms).")] = 0.0,
    duplicate: Annotated[float, typer.Option(help="Probability a message arrives twice.")] = 0.0,
    topology: Annotated[str, typer.Option(help="full, ring, line, star or geometric:RANGE.")] = "full",
    seed: Annotated[int, typer.Option(help="Seed of the faults (and of the generated scenario).")] = 0,
    timeout: Annotated[float, typer.Option(help="Seconds from the mission to give up (exit 1).")] = 60.0,
    startup_timeout: Annotated[float, typer.Option(help="Seconds to wait for every agent to be alive.")] = 30.0,
    kill: Annotated[list[str] | None, typer.Option(help="ID@SECONDS: SIGKILL an agent (repeatable).")] = None,
    restart: Annotated[list[str] | None, typer.Option(help="ID@SECONDS: start it again.")] = None,
    hang: Annotated[list[str] | None, typer.Option(help="ID@SECONDS: SIGSTOP an agent (a hung process).")] = None,
    resume: Annotated[list[str] | None, typer.Option(help="ID@SECONDS: SIGCONT it.")] = None,
    partition: Annotated[
        list[str] | None,
        typer.Option(
            help="'a0,a1|a2,a3@SECONDS': split the swarm into groups that cannot hear each other (repeatable)."
        ),
    ] = None,
    heal: Annotated[list[float] | None, typer.Option(help="SECONDS: end the partition (repeatable).")] = None,
    clock_skew: Annotated[
        list[str] | None, typer.Option(help="ID=+MS: shift an agent's wall clock by MS milliseconds (repeatable).")
    ] = None,
    faults_file: Annotated[
        Path | None,
        typer.Option(
            "--faults",
            help="TOML fault schedule: kills, restarts, hangs, partitions, heals, drop/latency "
            "changes and clock skews over time (the flags add to it).",
        ),
    ] = None,
    linger: Annotated[
        float | None,
        typer.Option(
            help="Seconds to keep watching silent agents, and departed ones not killed, after the "
            "result, publishing superseding revisions (default: 2 heartbeat timeouts)."
        ),
    ] = None,
    settle_ms: Annotated[
        float | None, typer.Option(help="Quiet period before an agent calls itself settled (default: one period).")
    ] = None,
    period_ms: Annotated[
        float | None, typer.Option(help="Consensus period: the fastest a bid is re-sent (default: max(100, 4 N) ms).")
    ] = None,
    swarm: Annotated[
        str | None, typer.Option(help="Swarm name (default: fresh random; --no-spawn: 'default').")
    ] = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
    no_spawn: Annotated[
        bool, typer.Option("--no-spawn", help="Do not spawn agents: use daemons already on --connect.")
    ] = False,
    weights: Annotated[
        Path | None,
        typer.Option(
            "--weights",
            "-w",
            help="Selector weights (.npz) for the ai-cbba agents this run spawns (sets AICBBA_WEIGHTS).",
        ),
    ] = None,
    max_agents: Annotated[
        int | None, typer.Option(help="Spawn up to N agents (default: what the memory available holds, at 60 MB each).")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result JSON.")] = False,
    out_file: Annotated[Path | None, typer.Option("--out", "-o", help="Also write the result JSON here.")] = None,
    plot: PlotFile = None,
    events: Events = None,
    drive: Drive = None,
    verbose: Verbose = False,
) -> None:
    """Spawn one process per agent, publish the mission, wait for convergence, print who does what."""
    from aicbba_daemon.daemon.live_events import load_events
    from aicbba_daemon.daemon.orchestrator import run_swarm

    from .swarm_checks import check_heuristic_flag, swarm_flag_error, swarm_scenario
    from .swarm_opts import swarm_options
    from .swarm_view import ProgressView

    check_heuristic_flag(algorithm, heuristic, ctx.get_parameter_source("heuristic"))
    scn = swarm_scenario(file, agents, tasks, seed)
    try:
        opts = swarm_options(
            faults_file=faults_file,
            kill=kill,
            restart=restart,
            hang=hang,
            resume=resume,
            partition=partition,
            heal=heal,
            clock_skew=clock_skew,
            linger=linger,
            zenoh=zenoh_flags(mode, connect, listen, config, no_multicast_scouting, cfg),
            algorithm="ai-cbba" if heuristic == "auto" else algorithm,
            heuristic=heuristic,
            seed=seed,
            drop=drop,
            latency_ms=latency_ms,
            jitter_ms=jitter_ms,
            duplicate=duplicate,
            topology=topology,
            timeout_s=timeout,
            startup_timeout_s=startup_timeout,
            settle_ms=settle_ms,
            period_ms=period_ms,
            swarm=swarm,
            spawn=not no_spawn,
            verbose=verbose,
            events=load_events(events) if events is not None else (),
            drive_speed=drive,
            improve=improve,
        )
    except ValueError as exc:
        die(swarm_flag_error(exc))
    from .swarm_checks import check_swarm

    check_swarm(
        scn, opts, file=file, agents=agents, tasks=tasks, max_agents=max_agents, weights=weights, out_file=out_file
    )
    check_plot_file(plot)
    _logging(verbose)
    interrupt_on_signals()
    with ProgressView(scn, enabled=not json_out) as view:
        try:
            result, code = run_swarm(scn, opts, on_tick=view.update)
        except ValueError as exc:
            die(str(exc))
        except (TimeoutError, RuntimeError, ConnectionError) as exc:
            die(str(exc), code=1)
        except KeyboardInterrupt as exc:
            from aicbba_daemon.core.verdict import INTERRUPT_EXITS

            name = getattr(exc, "signal", "SIGINT")
            die(f"interrupted by {name} before the mission started; every process was stopped", INTERRUPT_EXITS[name])
    if result.get("interrupted"):
        err.print(
            f"interrupted by {result.get('interrupted_by', 'SIGINT')}: the swarm was stopped; partial result follows"
        )
    _report(scn, result, code, json_out, out_file, plot)


def _report(
    scn: Any, result: dict[str, Any], code: int, json_out: bool, out_file: Path | None, plot: Path | None = None
) -> None:
    from .solve import improve_line
    from .swarm_view import live_lines, metrics_table

    text = to_json(result)
    problem = write_result(out_file, text + "\n") if out_file is not None else None
    plot_problem = write_map(plot, scn, result)  # the derived result's assignment, as printed
    if json_out:
        typer.echo(text)
    else:
        out.print(result_table(scn, result))
        out.print(summary_line(scn, result))
        out.print(metrics_table(result))
        improve_line(result)
    for line in live_lines(result):  # a live run's: stdout with the table, stderr when it failed
        if not json_out or result["live"]["exit_code"]:
            (out if result["live"]["exit_code"] == 0 else err).print(line, soft_wrap=True)
    verdict = result.get("verdict", {})
    for warning in verdict.get("warnings", []):
        err.print(f"warning: {warning}", soft_wrap=True)
    if code in (1, 3, 129, 130, 143):
        reasons = "; ".join(verdict.get("reasons", [])) or "verdict not ok"
        label = {1: "error: ", 3: "degraded: "}.get(code, "")  # an interrupted verdict's reasons say so
        err.print(f"{label}{reasons} (revision {verdict.get('revision', 0)}, exit {code})", soft_wrap=True)
    if code == 1 and not result.get("converged"):
        rows = result["metrics"]["per_agent"]
        last = ", ".join(
            f"{a}: "
            + (
                f"{r['digest']} {'settled' if r.get('settled') else 'unsettled'}"
                if r.get("reported")
                else f"no report {r.get('log', '')!r}"
            )
            for a, r in rows.items()
        )
        err.print(f"last reports: {last}", soft_wrap=True)
    map_failed = report_map(plot, plot_problem)
    if problem is not None:
        result_not_written(problem, text, printed=json_out)
    if map_failed:
        from aicbba_daemon.core.verdict import EXIT_NOT_WRITTEN

        raise typer.Exit(EXIT_NOT_WRITTEN)
    if code:
        raise typer.Exit(code)


def table2_command(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Directory for table2.csv, table2.json, table2.png.")],
    runs: Annotated[int, typer.Option(help="Swarm runs per number of agents.")] = 10,
    tasks: Annotated[int, typer.Option(help="Tasks per scenario.")] = 20,
    heuristic: Annotated[str, typer.Option("--heuristic", "-H", help="H1..H4.")] = "H1",
    seed: Annotated[int, typer.Option(help="Seed of the first scenario.")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the table as JSON.")] = False,
) -> None:
    """The paper's Table II (allocation time by number of agents) from real swarm runs, beside the paper's."""
    from aicbba_daemon.experiments.table2 import run_table2, write_outputs

    if runs < 1 or tasks < 1:
        die("--runs/--tasks: must be >= 1")
    if heuristic not in ("H1", "H2", "H3", "H4"):
        die(f"--heuristic: unknown '{heuristic}'")
    from .common import make_out_dir

    make_out_dir(out_dir)
    try:
        rows = run_table2(
            runs=runs, tasks=tasks, heuristic=heuristic, seed=seed, log=lambda m: err.print(m) if not json_out else None
        )
    except (TimeoutError, RuntimeError, ConnectionError) as exc:
        die(str(exc), code=1)
    files = write_outputs(rows, out_dir)
    if json_out:  # the shape of every experiment's --json: {files, metrics}
        typer.echo(to_json({"files": [str(f) for f in files], "metrics": {"rows": rows}}))
        return
    from .swarm_view import table2_table

    out.print(table2_table(rows))
    out.print("wrote " + ", ".join(str(f) for f in files))


_app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False, add_completion=False)
_app.command("agent")(agent_command)
_app.command("router")(router_command)
_app.add_typer(swarm_app, name="swarm")
_app.command("table2")(table2_command)

if __name__ == "__main__":
    _app()
