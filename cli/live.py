"""``aicbba swarm status``: the live view of a running swarm (agents, plans, tasks, agreement).

It reads the agents' tokens, beats and plans and learns the mission from an agent that runs it
(:mod:`aicbba_daemon.daemon.live_view`), so it works after the orchestrator exited. Exit 0
agreed, 1 not agreed, 3 silent, gone or partitioned agents (docs/cli.md).
"""

from __future__ import annotations

import json
import time
from typing import Annotated, Any

import typer

from .common import die, out, to_json
from .zenoh_flags import Cfg, Connect, Mode, NoScout, ZConfig, zenoh_flags


def status_table(view: dict[str, Any]) -> Any:
    """The view as a rich table: one row per agent, then the open and conflicting tasks."""
    from rich import box
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    table = Table(box=box.SIMPLE_HEAD, title=f"swarm {view['swarm']} · mission {view['mission'] or '-'}")
    for col in ("agent", "state", "agreed", "executing", "plan", "done (banked)"):
        table.add_column(col, overflow="fold")
    colour = {"live": "green", "silent": "yellow", "gone": "red"}
    for aid, a in view["agents"].items():
        table.add_row(
            aid,
            Text(a["state"], style=colour[a["state"]]),
            "yes" if a["agreed"] else "no",
            a["executing"] or "-",
            " ".join(a["plan"]) or "-",
            f"{' '.join(a['done'])} ({a['banked']:g})" if a["done"] else "-",
        )
    open_tasks = [t for t, v in view["tasks"].items() if v["state"] == "open"]
    verdict = "agreed" if view["agreed"] else ("partitioned" if view["partitioned"] else "not agreed")
    lines = [f"{verdict} · revision {view['revision']} · {len(view['tasks'])} tasks, {len(open_tasks)} open"]
    if open_tasks:
        lines.append("open: " + " ".join(open_tasks))
    if view["conflicts"]:
        lines.append("in two plans: " + " ".join(view["conflicts"]))
    for aid, why in view.get("infeasible", {}).items():
        lines.append(f"infeasible plan of {aid}: {'; '.join(why)}")
    return Group(table, Text("\n".join(lines)))


def status_command(
    swarm: Annotated[str, typer.Option(help="Swarm name: the key prefix aicbba/NAME/.")] = "default",
    watch: Annotated[bool, typer.Option("--watch", help="Refresh in place until Ctrl-C.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the view as JSON.")] = False,
    wait_s: Annotated[float, typer.Option("--wait", help="Seconds to listen before the view.")] = 1.5,
    mode: Mode = None,
    connect: Connect = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
) -> None:
    """The live view of a running swarm: agents, plans, open tasks, agreement.

    Agents are live, silent or gone; exit 0 agreed, 1 not agreed, 3 silent, gone or partitioned
    agents."""
    from aicbba_daemon.daemon.live_view import SwarmWatch
    from aicbba_daemon.transport.keys import SwarmKeys
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

    if not 0.1 <= wait_s <= 60:
        die("--wait: must be between 0.1 and 60 seconds")
    try:
        keys = SwarmKeys(swarm)
        flags = zenoh_flags(mode, connect, None, config, no_multicast_scouting, cfg)
        opts = ZenohOptions(**{k: v for k, v in flags.items() if v is not None})
    except ValueError as exc:
        die(str(exc))
    try:
        transport = ZenohTransport.open(opts, default_mode="client")
    except (ValueError, ConnectionError) as exc:
        die(str(exc), code=1)
    try:
        watcher = SwarmWatch(transport, keys).start()
        watcher.settled_in(wait_s)
        view = watcher.view()
        if watch:
            view = _watch(watcher, view, json_out)
        elif json_out:
            typer.echo(to_json(view))
        else:
            out.print(status_table(view))
    finally:
        transport.close()
    raise typer.Exit(view["exit_code"])


def _watch(watcher: Any, view: dict[str, Any], json_out: bool) -> dict[str, Any]:
    """Refresh the view twice a second until Ctrl-C (``--json``: one JSON line per change)."""
    from rich.live import Live

    last = None
    try:
        if json_out:
            while True:
                line = json.dumps(view, separators=(",", ":"))
                if line != last:
                    typer.echo(line)
                    last = line
                time.sleep(0.5)
                view = watcher.view()
        with Live(status_table(view), console=out, refresh_per_second=4) as live:
            while True:
                time.sleep(0.5)
                view = watcher.view()
                live.update(status_table(view))
    except KeyboardInterrupt:
        return view


task_app = typer.Typer(help="Task events on a running swarm: add and cancel tasks.", no_args_is_help=True)
Swarm = Annotated[str, typer.Option(help="Swarm name: the key prefix aicbba/NAME/.")]
Timeout = Annotated[float, typer.Option(help="Seconds to wait for the swarm's agreement (exit 1 after).")]
Replan = Annotated[str, typer.Option(help="What agents keep of their bundles: keep, last:N or full.")]
JsonOut = Annotated[bool, typer.Option("--json", help="Print the outcome as JSON.")]


def _read_tasks(file: str) -> list[dict[str, Any]]:
    """The task objects of FILE (``-``: stdin): one object or a list of them; exit 2 when malformed."""
    import sys
    from pathlib import Path

    try:
        text = sys.stdin.read() if file == "-" else Path(file).read_text()
    except OSError as exc:
        die(f"FILE: cannot read '{file}': {exc.strerror}")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        die(f"FILE: not JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})")
    tasks = doc if isinstance(doc, list) else [doc]
    if not tasks or not all(isinstance(t, dict) for t in tasks):
        die("FILE: must hold one task object or a non-empty list of task objects")
    return tasks


def _event(swarm: str, flags: dict[str, Any], timeout: float, json_out: bool, **event: Any) -> None:
    """Apply one task event to the running swarm and report (exit 0 agreed, 1 not, 2 bad input)."""
    from aicbba_daemon.daemon.live_view import SwarmWatch
    from aicbba_daemon.daemon.tasks import TaskError, announce, child_mission, event_result
    from aicbba_daemon.transport.keys import SwarmKeys
    from aicbba_daemon.transport.wire import check_replan
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

    if not 0 < timeout <= 3600:
        die("--timeout: must be in (0, 3600] seconds")
    try:
        check_replan(event["replan"], "--replan")
    except ValueError as exc:
        die(str(exc))
    try:
        keys = SwarmKeys(swarm)
        opts = ZenohOptions(**{k: v for k, v in flags.items() if v is not None})
    except ValueError as exc:
        die(str(exc))
    try:
        transport = ZenohTransport.open(opts, default_mode="client")
    except (ValueError, ConnectionError) as exc:
        die(str(exc), code=1)
    try:
        watch = SwarmWatch(transport, keys).start()
        watch.settled_in(1.5)
        mission = watch.mission()
        held = watch.held(mission) if mission else None
        if held is None:
            die(f"swarm: no agent of swarm '{swarm}' told its mission (is a mission running?)", code=1)
        try:
            finished = {t for t, v in watch.view()["tasks"].items() if v["state"] == "done"}
            child = child_mission(held[0], event.get("add", []), event.get("cancel", []), event["replan"], finished)
        except (TaskError, ValueError) as exc:
            die(str(exc))
        ok, elapsed, view = announce(transport, keys, watch, child, timeout)
    finally:
        transport.close()
    what = {"added": [t["id"] for t in event.get("add", [])], "cancelled": list(event.get("cancel", []))}
    result = event_result(child, ok, elapsed, view, **what)
    if json_out:
        typer.echo(to_json(result))
    else:
        owners = ", ".join(f"{t} -> {o or 'open'}" for t, o in result["owners"].items())
        done = f"agreed in {elapsed:.3f} s" if ok else f"no agreement within {timeout:g} s"
        gone = f"cancelled {' '.join(what['cancelled'])}; " if what["cancelled"] else ""
        added = f"added {owners}; " if owners else ""
        out.print(f"{added}{gone}{done} (mission {child.mission_id}, revision {child.revision})")
    raise typer.Exit(result["exit_code"])


@task_app.command("add")
def task_add(
    file: Annotated[str, typer.Argument(help="JSON: one task object or a list (scenario task format); - = stdin.")],
    swarm: Swarm = "default",
    timeout: Timeout = 10.0,
    replan: Replan = "keep",
    json_out: JsonOut = False,
    mode: Mode = None,
    connect: Connect = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
) -> None:
    """Add tasks to the running mission; they are auctioned without a restart.

    Exit 0 once the swarm agreed on their owners (or on leaving them open), 1 no agreement within
    --timeout, 2 bad input (malformed, duplicate or retired id)."""
    tasks = _read_tasks(file)
    flags = zenoh_flags(mode, connect, None, config, no_multicast_scouting, cfg)
    _event(swarm, flags, timeout, json_out, add=tasks, replan=replan)


@task_app.command("cancel")
def task_cancel(
    ids: Annotated[list[str], typer.Argument(help="Task ids to retire: they leave every plan and never come back.")],
    swarm: Swarm = "default",
    timeout: Timeout = 10.0,
    replan: Replan = "keep",
    json_out: JsonOut = False,
    mode: Mode = None,
    connect: Connect = None,
    config: ZConfig = None,
    no_multicast_scouting: NoScout = False,
    cfg: Cfg = None,
) -> None:
    """Cancel tasks of the running mission: they leave every plan and never come back.

    Exit 0 once the swarm agreed without them, 1 no agreement within --timeout, 2 bad input (an
    unknown or already retired id)."""
    if len(set(ids)) != len(ids):
        die("ID: a task id is given twice")
    flags = zenoh_flags(mode, connect, None, config, no_multicast_scouting, cfg)
    _event(swarm, flags, timeout, json_out, cancel=ids, replan=replan)
