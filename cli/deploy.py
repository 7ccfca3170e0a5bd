"""``aicbba deploy init``: identities (a CA, per-agent certificates) and zenoh configs with access control."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import die, out, to_json

deploy_app = typer.Typer(help="Deployment identities: mutual TLS and access control for a swarm.", no_args_is_help=True)


@deploy_app.command("init")
def init_command(
    agents: Annotated[str, typer.Option(help="Agent ids, comma-separated (a0,a1,...): one identity each.")],
    endpoint: Annotated[str, typer.Option(help="The router's endpoint as clients reach it: tls/HOST:PORT.")],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Folder for the CA, identities and configs.")],
    swarm: Annotated[str | None, typer.Option(help="Fix the rules to this swarm name (default: any swarm).")] = None,
    router_name: Annotated[
        list[str] | None,
        typer.Option(
            help="Another router's host name or address for router.pem (a router per robot group; repeatable)."
        ),
    ] = None,
    days: Annotated[int, typer.Option(help="Validity of the identity certificates (days).")] = 365,
    force: Annotated[bool, typer.Option(help="Overwrite files that already exist in --out.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON summary.")] = False,
) -> None:
    """Write DIR/ca.pem, DIR/router.json5 and, for each agent id and 'orchestrator', DIR/ID.pem,
    DIR/ID.key (v3, CN = ID, subjectAltName) and DIR/ID.json5 (client, mutual TLS)."""
    from aicbba_daemon.deploy import init, parse_agents

    try:
        summary = init(
            parse_agents(agents),
            endpoint,
            out_dir,
            swarm=swarm,
            days=days,
            force=force,
            router_names=tuple(router_name or ()),
        )
    except ValueError as exc:
        known = ("agents", "endpoint", "swarm", "days", "out", "router-name")
        die(f"--{exc}" if str(exc).split(":")[0] in known else str(exc))
    except RuntimeError as exc:  # the cryptography package is missing
        die(str(exc))
    except OSError as exc:
        die(f"--out: cannot write {out_dir} ({exc.strerror or exc})", code=1)
    if json_out:
        typer.echo(to_json(summary))
        return
    out.print(
        f"wrote {len(summary['files'])} files to {summary['out']} (identities: {', '.join(summary['identities'])})"
    )
    for role, cmd in summary["commands"].items():
        out.print(f"  {role:<12} {cmd}", soft_wrap=True)
    out.print(
        f"keep {summary['out']}/ca.key off the robots; copy each robot only ca.pem and its own ID.* files",
        soft_wrap=True,
    )
