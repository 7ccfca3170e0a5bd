"""Shared CLI helpers: one-line errors with exit code 2, atomic output files, result tables."""

from __future__ import annotations

import json
import math
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import typer
from rich.console import Console
from rich.table import Table

from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.files.atomic import check_target, write_text

if TYPE_CHECKING:  # the model (numpy) loads when a scenario does, not when the CLI starts
    from aicbba_daemon.core.model import Scenario

out = Console()
err = Console(stderr=True)

#: Exit code for bad input (as click does for usage errors).
EXIT_BAD_INPUT = 2


def die(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``error: message`` on one line to stderr and exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def option_error(exc: Exception, options: dict[str, str] | None = None) -> str:
    """Rewrite a library error ``field: problem`` to name the CLI option (``--field-name: problem``)."""
    field, sep, problem = str(exc).partition(": ")
    if not sep or " " in field:
        return str(exc)
    name = (options or {}).get(field, "--" + field.replace("_", "-"))
    return f"{name}: {problem}"


def load_or_die(path: Path | str, *, warn: bool = True) -> Scenario:
    """Load and validate a scenario file (``-`` reads stdin), or exit 2 with the field that is wrong.

    Legal but suspicious content (a task no agent can do) gives one ``warning:`` line on stderr.
    """
    from aicbba_daemon.core.validate import load_scenario, loads_scenario, scenario_warnings

    try:
        if str(path) == "-":
            scn = loads_scenario(sys.stdin.read())
        else:
            scn = load_scenario(path)
    except ScenarioError as exc:
        die(scenario_error(path, exc))
    if warn:
        for line in scenario_warnings(scn):
            typer.echo(f"warning: {line}", err=True)
    return scn


def scenario_error(path: Path | str, exc: ScenarioError) -> str:
    """The one-line message of a scenario error: ``FILE: field: problem`` (``<stdin>`` for ``-``)."""
    where = "<stdin>" if str(path) == "-" else path
    return f"{where}: {exc.problem}" if exc.field == "file" else f"{where}: {exc}"


def check_out_file(path: Path | str | None, option: str = "--out") -> None:
    """Exit 2 with one line when ``path`` cannot be written as a file (a directory, a missing folder)."""
    if path is None:
        return
    try:
        check_target(path)
    except ValueError as exc:
        die(f"{option}: {exc}")


def make_out_dir(path: Path, option: str = "--out") -> None:
    """Create the output directory ``path``; exit 2 in one line when it is a file or cannot be made."""
    if path.exists() and not path.is_dir():
        die(f"{option}: {path} is a file (expected a directory)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        die(f"{option}: cannot create {path} ({exc.strerror or exc})")


def write_atomic(path: Path | str, text: str, option: str = "--out") -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename: never half-written; the mode
    follows the umask; a killed run's temporaries in that folder are cleaned."""
    check_out_file(path, option)
    write_text(path, text)


def write_result(path: Path | str, text: str, option: str = "--out") -> str | None:
    """Write a result document to ``path`` like :func:`write_atomic`; when that fails (a full or
    read-only file system found only now, an I/O error), return the one-line error instead of
    raising, so the caller still prints the result (see :func:`result_not_written`)."""
    try:
        check_target(path)
        write_text(path, text)
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        return f"{option}: cannot write {path} ({why}); the result is on stdout"
    return None


def result_not_written(problem: str, text: str, printed: bool) -> NoReturn:
    """The result could not be written: it goes to stdout (unless already printed there as JSON),
    one error line, exit :data:`~aicbba_daemon.core.verdict.EXIT_NOT_WRITTEN`."""
    from aicbba_daemon.core.verdict import EXIT_NOT_WRITTEN

    if not printed:
        typer.echo(text)
    die(problem, code=EXIT_NOT_WRITTEN)


def to_json(obj: Any) -> str:
    """JSON text for a result: numpy values made plain, infinities as null."""
    return json.dumps(_sanitize(obj), indent=2, default=_plain)


def _plain(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _sanitize(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_sanitize(v) for v in obj]
    return obj


def result_table(scn: Scenario, result: dict[str, Any]) -> Table:
    """Who does what: one row per agent with its tasks in order, distance and path score."""
    from aicbba_daemon.core.scoring import path_length, path_score, paths_from_assignment

    heuristic = f" ({result['heuristic']})" if result.get("heuristic") else ""
    title = f"{result['scenario']}: {result['algorithm']}{heuristic}"
    table = Table(title=title)
    for col in ("agent", "tasks (in order)"):
        table.add_column(col, justify="left")
    for col in ("distance", "score"):
        table.add_column(col, justify="right")
    paths = paths_from_assignment(scn, result["assignment"])
    for i, (aid, path) in enumerate(zip(scn.agent_ids, paths)):
        tasks = " → ".join(scn.task_ids[j] for j in path) or "—"
        table.add_row(aid, tasks, f"{path_length(scn.problem, i, path):.1f}", f"{path_score(scn.problem, i, path):.1f}")
    return table


def phrase_lines(parts: list[str], width: int | None = None, sep: str = " · ") -> str:
    """Join ``parts`` with ``sep``, breaking lines only between parts (never mid-phrase) to fit
    ``width`` columns (default: the terminal's)."""
    width = width or out.width
    lines: list[str] = []
    for part in parts:
        if lines and len(lines[-1]) + len(sep) + len(part) <= width:
            lines[-1] += sep + part
        else:
            lines.append(part)
    return "\n".join(lines)


def summary_line(scn: Scenario, result: dict[str, Any]) -> str:
    """One line of headline figures under the table."""
    m = result.get("metrics", {})
    parts = [
        f"score {result['score']:.2f}",
        f"tasks {result['tasks_assigned']}/{scn.n_tasks}",
        f"avg distance {result['average_distance']:.1f}",
        f"converged {'yes' if result['converged'] else 'NO'}",
        f"conflicts {result['conflicts']}",
    ]
    if result.get("interrupted"):
        parts.insert(0, "INTERRUPTED (partial result)")
    if "rounds" in m:
        parts += [f"rounds {m['rounds']}", f"messages {m['messages_sent']}", f"bytes {m['bytes_sent']}"]
    if "wall_s" in m:
        parts.append(f"{m['wall_s'] * 1000:.1f} ms")
    return phrase_lines(parts)


def interrupt_on_signals() -> None:
    """SIGTERM and SIGHUP stop ``swarm run`` like Ctrl-C (a partial result), exit 143 / 129."""

    from aicbba_daemon.core.verdict import Interrupted

    def _raise(signum: int, frame: object) -> None:
        raise Interrupted(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _raise)
