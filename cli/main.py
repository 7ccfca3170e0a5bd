"""The ``aicbba`` console script: command groups joined with ``add_typer``."""

from __future__ import annotations

import typer

from . import scenario
from .solve import solve_command

app = typer.Typer(
    name="aicbba",
    help="Distributed multi-robot task allocation: CBBA, AI-CBBA and agent daemons over Zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.add_typer(scenario.app, name="scenario")
app.command("solve")(solve_command)


def main() -> None:
    """Entry point of the console script."""
    app()


if __name__ == "__main__":
    main()
