"""Write docs/cli.md from the console script itself, so the reference never drifts from the code.

    python -m aicbba_cli.docgen > docs/cli.md

A test regenerates it and compares with the committed file.
"""

from __future__ import annotations

from typer._click.core import Context  # typer vendors click: its Context renders option types

from .main import full_command

HEADER = """# Command reference

Generated from the `aicbba` console script by `python -m aicbba_cli.docgen > docs/cli.md`; a test keeps
it in sync. `aicbba --version` (`-V`) prints the version; `aicbba --install-completion` installs
shell completion (`--show-completion` prints it). Commands that report take `--json`.

## Exit codes

| code | meaning |
| --- | --- |
| 0 | success; for `solve` and `swarm run`: converged, conflict-free, feasible, one connected component |
| 1 | `solve`, `swarm run`: not converged, conflicting or infeasible (see `verdict.reasons`); could not start |
| 2 | bad input: a file, field or flag, one `error:` line on stderr naming it; contradictory or ignored flags |
| 3 | `solve`, `swarm run`: converged per component only (a disconnected topology, a partition, silent agents) |
| 4 | `solve`, `swarm run`: the result could not be written to `--out` (a full disk): it is on stdout |
| 129 | `swarm run` interrupted by SIGHUP: the partial result, `interrupted: true`, `interrupted_by: "SIGHUP"` |
| 130 | interrupted (Ctrl-C, SIGINT); `swarm run` prints the partial result with `interrupted: true` |
| 143 | `swarm run` interrupted by SIGTERM: the partial result, `interrupted: true`, `interrupted_by: "SIGTERM"` |

The exit code of `solve` and `swarm run` is `verdict.exit_code` of their result
(`aicbba_daemon.core.verdict`), or 129 / 130 / 143 when it was interrupted (its reason then says
`interrupted by SIG...`, not the timeout); when it is not 0, one line on stderr gives the
verdict's reasons.

## Files

A scenario argument may be `-` to read the scenario from stdin. The files of `solve`, `swarm run`,
`scenario generate`, `dataset generate`, `train` and `experiment fig3|fig4|fig5|optimality`
(results, scenarios, datasets, weights, CSV, JSON and PNG) are written to a temporary file
`.aicbba-tmp-PID-...` in the same folder and renamed into place: never half-written, the
temporary is removed on every exit (Ctrl-C and SIGTERM included), a killed run's temporaries are
removed by the next run writing into that folder, and the file's mode follows the umask (0644
under umask 022). A directory given where a file is expected (or the reverse), or a folder that
cannot be written (a read-only file system), is one error line, exit 2, before anything runs.
An output naming a symbolic link replaces the link's target (the link stays); one naming a
device or a FIFO (`/dev/stdout`, a named pipe) is written through, never replaced. A result that
cannot be written at the end (exit 4) is printed on stdout instead, with one `error:` line.
`--plot FILE.png` on `solve` and `swarm run` also draws the map of the result (agents' starts
and ends, tasks in their owner's colour with one marker per required capability, unassigned
tasks as crosses, each agent's path from its start through its tasks in order to its end) from
the printed result, so from the derived assignment; the result on stdout and in `--out` is the
same with or without it, and `map: FILE` goes to stderr. Without matplotlib (`pip install
".[plot]"`), or for a name not ending in `.png`, it is one error line, exit 2, before anything
runs; a map that cannot be written at the end is one `error:` line, exit 4.
`--weights FILE` on `solve -a ai-cbba` and `swarm run -a ai-cbba` uses other selector
weights than the shipped ones; `swarm run` passes them to the agents it spawns in the environment
variable `AICBBA_WEIGHTS` (daemons started elsewhere load whatever `AICBBA_WEIGHTS` names where
they run, else the shipped weights, so `--weights` is refused with `--no-spawn`).
"""


def _param_row(p, ctx) -> str:
    is_arg = p.param_type_name == "argument"
    names = f"`{p.name.upper()}`" if is_arg else ", ".join(f"`{o}`" for o in (p.opts + p.secondary_opts))
    # the type as --help shows it: display_type on typer 0.29; make_metavar on 0.28 (which gives an
    # argument's name there, hence its type's name)
    if hasattr(p, "display_type"):
        shown_type = p.display_type(ctx)
    else:
        shown_type = p.type.name if is_arg else p.make_metavar(ctx)
    kind = "flag" if getattr(p, "is_flag", False) else shown_type.strip("<>")
    if getattr(p, "multiple", False):
        kind = kind.removeprefix("list[").removesuffix("]") + ", repeatable"  # 0.29: list[str]; 0.28: str
    elif is_arg and p.nargs == -1:
        kind = kind.removeprefix("list[").removesuffix("]") + (", one or more" if p.required else ", any number")
    default = p.default if not callable(p.default) else None
    unset = default is None or default is False or (isinstance(default, (tuple, list)) and not default)
    shown = "" if unset or getattr(p, "is_flag", False) else f"`{default}`"
    text = (getattr(p, "help", None) or "").replace("|", "\\|")
    if is_arg:
        text = ("required: " if p.required else "optional: ") + text
    elif p.required:
        text = "**required**: " + text
    return f"| {names} | {kind} | {shown} | {text} |"


def _command(path: str, cmd) -> list[str]:
    lines = [f"## `aicbba {path}`", "", (cmd.help or "").strip(), ""]
    params = [p for p in cmd.params if p.name != "help"]
    if params:
        lines += ["| option | type | default | meaning |", "| --- | --- | --- | --- |"]
        ctx = Context(cmd)
        lines += [_param_row(p, ctx) for p in params]
        lines.append("")
    return lines


def _walk(prefix: str, group) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    for name in sorted(group.commands):
        cmd = group.commands[name]
        path = f"{prefix} {name}".strip()
        out += _walk(path, cmd) if hasattr(cmd, "commands") else [(path, cmd)]
    return out


def render() -> str:
    """The whole reference as markdown."""
    root = full_command()
    lines = [HEADER]
    for path, cmd in _walk("", root):
        lines += _command(path, cmd)
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    print(render(), end="")
