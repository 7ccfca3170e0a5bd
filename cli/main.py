"""The ``aicbba`` console script: command groups joined with ``add_typer``.

Heavy dependencies stay out of start-up: zenoh is imported by the daemon commands when they run,
torch only by ``aicbba train``, matplotlib only by the experiments that plot.
"""

from __future__ import annotations

import typer
import typer.rich_utils

from . import scenario
from .daemon import agent_command, router_command, swarm_app, table2_command
from .learned import dataset_app, experiment_app, model_app, train_command
from .solve import solve_command

def _one_line_error(exc) -> None:
    """Usage errors (bad option values, unknown options) as one ``error:`` line, exit code 2."""
    typer.echo(f"error: {exc.format_message()}", err=True)


typer.rich_utils.rich_format_error = _one_line_error  # typer's boxed error -> the contract's one line

app = typer.Typer(
    name="aicbba",
    help="Distributed multi-robot task allocation: CBBA, AI-CBBA and agent daemons over Zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.add_typer(scenario.app, name="scenario")
app.command("solve")(solve_command)
app.add_typer(swarm_app, name="swarm")
app.command("agent")(agent_command)
app.command("router")(router_command)
from .deploy import deploy_app  # noqa: E402  (aicbba deploy init: identities and access control)
app.add_typer(deploy_app, name="deploy")
app.add_typer(dataset_app, name="dataset")
app.command("train")(train_command)
app.add_typer(model_app, name="model")
experiment_app.command("table2")(table2_command)
app.add_typer(experiment_app, name="experiment")


def main() -> None:
    """Entry point of the console script."""
    app()


if __name__ == "__main__":
    main()
