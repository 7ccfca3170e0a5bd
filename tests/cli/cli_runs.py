"""Running the ``aicbba`` app in-process in tests, and reading its one-line errors.

Imported as ``from cli_runs import run, one_line`` (tests/cli is on sys.path: pytest prepends it).
"""

from __future__ import annotations

from typer.testing import CliRunner

from aicbba_cli.main import app


def run(*args: str, stdin: str | None = None):
    """``aicbba ARGS`` through typer's runner (exceptions propagate), with ``stdin`` as input."""
    return CliRunner().invoke(app, list(args), input=stdin, catch_exceptions=False)


def one_line(stderr: str) -> str:
    """The only non-blank line of ``stderr`` (fails when there are more)."""
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    return lines[0]
