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
    for col in ("agent", "state", "agreed", "executing", "plan"):
        table.add_column(col, overflow="fold")
    colour = {"live": "green", "silent": "yellow", "gone": "red"}
    for aid, a in view["agents"].items():
        table.add_row(
            aid,
            Text(a["state"], style=colour[a["state"]]),
            "yes" if a["agreed"] else "no",
            a["executing"] or "-",
            " ".join(a["plan"]) or "-",
        )
    open_tasks = [t for t, v in view["tasks"].items() if v["state"] == "open"]
    verdict = "agreed" if view["agreed"] else ("partitioned" if view["partitioned"] else "not agreed")
    lines = [f"{verdict} · revision {view['revision']} · {len(view['tasks'])} tasks, {len(open_tasks)} open"]
    if open_tasks:
        lines.append("open: " + " ".join(open_tasks))
    if view["conflicts"]:
        lines.append("in two plans: " + " ".join(view["conflicts"]))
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
    """The live view of a running swarm: agents live/silent/gone, each plan, open tasks, agreement.
    Exit 0 agreed, 1 not agreed, 3 silent, gone or partitioned agents."""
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
