"""``aicbba agent``'s robot flags: the description a daemon brings to join a live mission it is
not in (docs/live.md, "Agents join"): ``--describe FILE`` (one agent object, the scenario's agent
format) and flags for its fields, which override the file's
(``aicbba_daemon.daemon.config.robot_description`` builds it, for the lean entry too)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

Describe = Annotated[
    Path | None,
    typer.Option(
        help="Its robot as a JSON agent object (the scenario's agent format): joins a live mission it is not in."
    ),
]
Start = Annotated[str | None, typer.Option(help="Its robot's start, X,Y[,Z] (a description; overrides --describe).")]
End = Annotated[str | None, typer.Option(help="Where its robot must end, X,Y[,Z].")]
Energy = Annotated[float | None, typer.Option(help="Its robot's energy budget.")]
Epd = Annotated[float | None, typer.Option("--energy-per-distance", help="Its robot's energy per unit of distance.")]
Capacity = Annotated[int | None, typer.Option(help="How many tasks its robot may hold.")]
Capability = Annotated[list[str] | None, typer.Option(help="A capability of its robot (repeat for more).")]

Events = Annotated[
    Path | None,
    typer.Option(
        "--events",
        help="TOML schedule of live events after the first result: add, cancel, started, done, "
        "failed, report, join, leave, kill, restart, partition, heal (docs/live.md).",
    ),
]
Drive = Annotated[
    float | None,
    typer.Option(
        "--drive", help="Robots drive along their plans at SPEED units/s, finishing tasks as they reach them."
    ),
]

#: ``swarm run --improve/--no-improve``.
Improve = Annotated[
    bool,
    typer.Option(
        "--improve/--no-improve",
        help="Improvement phase once the swarm agrees (default on); --no-improve: the paper's plain CBBA.",
    ),
]
