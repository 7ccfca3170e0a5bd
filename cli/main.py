"""The ``aicbba`` console script: a root group that imports a command's module only when it runs.

Start-up stays light (``python benchmarks/bench_startup.py`` measures it): ``aicbba --help`` lists
the commands from :data:`COMMANDS` without importing them, and ``aicbba solve`` imports the solve
command's module, not the daemon's or the learned selector's. Heavy dependencies go further out:
zenoh is imported by the daemon commands when they run, torch only by ``aicbba train``,
matplotlib only by the experiments that plot.

Usage errors (bad option values, unknown options) come as one ``error:`` line, exit code 2: the
root group runs typer with ``standalone_mode=False`` and prints the usage errors itself. Option
values are converted by :mod:`.values` with click's rules on every typer version (typer 0.29 would
import pydantic for them when a command runs).
"""

from __future__ import annotations

import difflib
import importlib
import sys
from collections.abc import Sequence
from typing import Annotated, Any

import typer
import typer.core
import typer.main
from typer._click import Command, Context  # typer vendors click (0.28 on): its classes, not click's
from typer._click.exceptions import ClickException, NoArgsIsHelpError, NoSuchOption, UsageError

from .values import convert_flag, convert_plain_values

#: Each top-level command: (module, attribute, the one line ``aicbba --help`` shows). The attribute
#: is a ``typer.Typer`` (a group) or a command function; a test checks the lines against the help
#: the loaded commands give. Order: as ``aicbba --help`` lists them.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "solve": (
        ".solve",
        "solve_command",
        "Allocate the scenario's tasks in-process and print who does what (or the result JSON).",
    ),
    "agent": (
        ".daemon",
        "agent_command",
        "Run one agent daemon: join the swarm, take missions, bid, settle (client to a router by default).",
    ),
    "router": (
        ".daemon",
        "router_command",
        "Run a Zenoh router (a Python session in router mode; default listen tcp/0.0.0.0:7447).",
    ),
    "train": (
        ".learned",
        "train_command",
        "Train the heuristic-score GCN (torch) and write weights plus their metrics.",
    ),
    "scenario": (".scenario", "app", "Generate and validate scenario files."),
    "swarm": (".daemon", "swarm_app", "Swarms of agent processes over Zenoh."),
    "task": (".live", "task_app", "Task events on a running swarm: add and cancel tasks."),
    "deploy": (".deploy", "deploy_app", "Deployment identities: mutual TLS and access control for a swarm."),
    "dataset": (".learned", "dataset_app", "Training data for the heuristic selector."),
    "model": (".learned", "model_app", "The shipped heuristic-selector model."),
    "experiment": (".experiments", "experiment_app", "The paper's figures 3-5, Table II and an optimality table."),
}


def _one_line_error(exc: ClickException) -> None:
    """A usage error as one ``error:`` line on stderr.

    A bare group (``aicbba``, ``aicbba swarm``) has already printed its help: nothing to add.
    """
    if isinstance(exc, NoArgsIsHelpError):
        return
    message = _no_such_option(exc) if isinstance(exc, NoSuchOption) else exc.format_message()
    typer.echo(f"error: {message}", err=True)


def _no_such_option(exc: NoSuchOption) -> str:
    """``No such option: --x``, suggesting only a near spelling (click suggests any weak match)."""
    name = exc.option_name
    options = sorted(exc.possibilities or ())
    near = difflib.get_close_matches(name.lstrip("-"), [o.lstrip("-") for o in options], n=1, cutoff=0.75)
    ctx = exc.ctx
    hint = f" (did you mean --{near[0]}?)" if near else (f" (see {ctx.command_path} --help)" if ctx else "")
    return f"No such option: {name}{hint}"


def _build(name: str, obj: Any) -> Command:
    """The click command typer makes of ``obj`` (a ``typer.Typer`` or a command function) as ``name``,
    its plain values converted by the CLI (:mod:`.values`: typer 0.29 would import pydantic for them)."""
    holder = typer.Typer(add_completion=False)
    holder.callback()(lambda: None)  # a group, so that the command keeps its name
    if isinstance(obj, typer.Typer):
        holder.add_typer(obj, name=name)
    else:
        holder.command(name)(obj)
    group = typer.main.get_command(holder)
    assert isinstance(group, typer.core.TyperGroup)
    return _flags_take_no_value(convert_plain_values(group.commands[name]))


def _flags_take_no_value(cmd: Command) -> Command:
    """``cmd`` (and its subcommands) with an empty metavar on every flag: typer 0.29 shows one,
    ``--json <bool>``, even on its own ``--install-completion``; 0.28 shows none."""
    for p in [*cmd.params, cmd.get_help_option(Context(cmd))]:
        if getattr(p, "is_flag", False) and p is not None and p.metavar is None:
            p.metavar = ""
    for sub in getattr(cmd, "commands", {}).values():
        _flags_take_no_value(sub)
    return cmd


class LazyRoot(typer.core.TyperGroup):
    """The root group: lists :data:`COMMANDS` without importing them, imports one when it is used."""

    def list_commands(self, ctx: Context) -> list[str]:
        return list(COMMANDS)

    def get_params(self, ctx: Context) -> list[Any]:
        params = super().get_params(ctx)  # typer adds --install-completion and --show-completion here
        for p in params:
            if getattr(p, "is_flag", False) and p.metavar is None:
                p.metavar = ""
            convert_flag(p)
        return params

    def load(self, name: str) -> Command | None:
        """The real command ``name`` (imported on first use), or None for an unknown name."""
        if name not in self.commands and name in COMMANDS:
            module, attribute, _ = COMMANDS[name]
            self.commands[name] = _build(name, getattr(importlib.import_module(module, __package__), attribute))
        return self.commands.get(name)

    def get_command(self, ctx: Context, cmd_name: str) -> Command | None:
        """For listing (help, completion of names): the loaded command, else a stand-in with its line."""
        if cmd_name in self.commands or cmd_name not in COMMANDS:
            return self.commands.get(cmd_name)
        return typer.core.TyperCommand(cmd_name, help=COMMANDS[cmd_name][2])

    def resolve_command(self, ctx: Context, args: list[str]) -> tuple[str | None, Command | None, list[str]]:
        """Import the command named first (typer's "did you mean" looks among the loaded ones only)."""
        if args:
            self.load(args[0])
        try:
            return super().resolve_command(ctx, args)
        except UsageError as exc:
            near = difflib.get_close_matches(args[0], list(COMMANDS)) if args and self.suggest_commands else []
            if near and "Did you mean" not in exc.message:
                exc.message = f"{exc.message.rstrip('.')}. Did you mean {', '.join(repr(m) for m in near)}?"
            raise

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        """typer's ``main``; in standalone mode, usage errors as one line and the exit code as exit."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except ClickException as exc:
            _one_line_error(exc)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("Aborted!", err=True)
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)  # an int is a typer.Exit's code


def _version(value: bool) -> None:
    if value:
        from aicbba_daemon import __version__  # the one place the version is written (pyproject reads it)

        typer.echo(f"aicbba {__version__}")
        raise typer.Exit(0)


app = typer.Typer(
    name="aicbba",
    cls=LazyRoot,
    help="Distributed multi-robot task allocation: CBBA, AI-CBBA and agent daemons over Zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
)


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", "-V", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Distributed multi-robot task allocation: CBBA, AI-CBBA and agent daemons over Zenoh."""


def full_command() -> LazyRoot:
    """The root click group with every command loaded (for walking the whole tree: docs, tests)."""
    root = typer.main.get_command(app)
    assert isinstance(root, LazyRoot)
    for name in COMMANDS:
        root.load(name)
    return root


def main() -> None:
    """Entry point of the console script (also ``python -m aicbba_cli.main``, under the same name)."""
    app(prog_name="aicbba")


if __name__ == "__main__":
    main()
