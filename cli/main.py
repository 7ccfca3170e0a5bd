"""The ``aicbba`` console script: command groups joined with ``add_typer``.

Heavy dependencies stay out of start-up: zenoh is imported by the daemon commands when they run,
torch only by ``aicbba train``, matplotlib only by the experiments that plot.
"""

from __future__ import annotations

import difflib
import importlib.abc
import importlib.util
import sys
import types
from typing import Annotated, Any

import typer
import typer.core

from . import scenario
from .daemon import agent_command, router_command, swarm_app, table2_command
from .learned import dataset_app, experiment_app, model_app, train_command
from .solve import solve_command


def _one_line_error(exc: Any) -> None:
    """Usage errors (bad option values, unknown options) as one ``error:`` line, exit code 2.

    A bare group (``aicbba``, ``aicbba swarm``) has already printed its help: nothing to add.
    """
    if type(exc).__name__ == "NoArgsIsHelpError":
        return
    message = exc.format_message()
    if type(exc).__name__ == "NoSuchOption":
        message = _no_such_option(exc)
    typer.echo(f"error: {message}", err=True)


def _no_such_option(exc: Any) -> str:
    """``No such option: --x``, suggesting only a near spelling (click suggests any weak match)."""
    name = exc.option_name
    options = sorted(exc.possibilities or ())
    near = difflib.get_close_matches(name.lstrip("-"), [o.lstrip("-") for o in options], n=1, cutoff=0.75)
    ctx = getattr(exc, "ctx", None)
    hint = f" (did you mean --{near[0]}?)" if near else (f" (see {ctx.command_path} --help)" if ctx else "")
    return f"No such option: {name}{hint}"


#: What ``typer.rich_utils`` imports but uses only for markdown help (we use rich markup) and for
#: pretty tracebacks (off): markdown_it and pygments, about 80 ms of every ``--help``.
_DEFERRED = {"rich.markdown": "Markdown", "rich.traceback": "Traceback"}


def _deferred(modname: str, clsname: str) -> types.ModuleType:
    """A stand-in module whose class builds the real one on first use (importing it then)."""

    def new(cls: type, *args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(modname), clsname)(*args, **kwargs)

    stub = types.ModuleType(modname)
    setattr(stub, clsname, type(clsname, (), {"__new__": new}))
    return stub


class _OneLineErrors(importlib.abc.MetaPathFinder):
    """Patch typer's boxed error into the contract's one line when ``typer.rich_utils`` loads.

    Typer imports its rich formatting (about 0.1 s, markdown and syntax highlighting included)
    only to print help or an error; patching it on import keeps it out of every other start-up.
    While it loads, :data:`_DEFERRED` modules not loaded yet are stand-ins (removed right after,
    so any later import gets the real module).
    """

    def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
        if name != "typer.rich_utils":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        inner = spec.loader

        class Loader(importlib.abc.Loader):
            def create_module(self, spec: Any) -> Any:
                return inner.create_module(spec)

            def exec_module(self, module: Any) -> None:
                stubs = [m for m in _DEFERRED if m not in sys.modules]
                sys.modules.update({m: _deferred(m, _DEFERRED[m]) for m in stubs})
                try:
                    inner.exec_module(module)
                finally:
                    for m in stubs:
                        del sys.modules[m]
                module.rich_format_error = _one_line_error

        spec.loader = Loader()
        return spec


if "typer.rich_utils" in sys.modules:  # already loaded (by a test, say): patch it now
    sys.modules["typer.rich_utils"].rich_format_error = _one_line_error  # type: ignore[attr-defined]
else:
    sys.meta_path.insert(0, _OneLineErrors())


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"aicbba {version('aicbba')}")
        except PackageNotFoundError:
            typer.echo("aicbba (not installed: version unknown)")
        raise typer.Exit(0)


app = typer.Typer(
    name="aicbba",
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
from .faults import faults_command  # noqa: E402  (aicbba experiment faults: the fault campaign)

experiment_app.command("faults")(faults_command)
app.add_typer(experiment_app, name="experiment")


def main() -> None:
    """Entry point of the console script (also ``python -m cli.main``, under the same name)."""
    app(prog_name="aicbba")


if __name__ == "__main__":
    main()
