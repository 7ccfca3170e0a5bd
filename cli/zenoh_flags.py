"""Zenoh's common flags for the commands that open sessions (``-m -e -l -c --no-multicast-scouting
--cfg``, with zenoh's precedence), and their translation into ``ZenohOptions`` fields."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

Mode = Annotated[str | None, typer.Option("--mode", "-m", help="Zenoh mode: client, peer or router.")]
Connect = Annotated[list[str] | None, typer.Option("--connect", "-e", help="Endpoint to connect to (repeatable).")]
Listen = Annotated[list[str] | None, typer.Option("--listen", "-l", help="Endpoint to listen on (repeatable).")]
ZConfig = Annotated[Path | None, typer.Option("--config", "-c", help="Zenoh JSON5 config file.")]
NoScout = Annotated[bool, typer.Option("--no-multicast-scouting", help="Disable zenoh's multicast scouting.")]
Cfg = Annotated[list[str] | None, typer.Option("--cfg", help="Zenoh config KEY:VALUE (JSON5 value), repeatable.")]
Verbose = Annotated[bool, typer.Option("--verbose", "-v", help="Log to stderr.")]


def zenoh_flags(
    mode: str | None,
    connect: list[str] | None,
    listen: list[str] | None,
    config: Path | None,
    no_scout: bool,
    cfg: list[str] | None,
) -> dict[str, Any]:
    return {
        "mode": mode,
        "connect": tuple(connect or ()),
        "listen": tuple(listen or ()),
        "config": str(config) if config else None,
        "no_multicast_scouting": no_scout or None,
        "cfg": tuple(cfg or ()),
    }
