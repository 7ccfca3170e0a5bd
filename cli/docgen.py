"""Write docs/cli.md from the console script itself, so the reference never drifts from the code.

    python -m cli.docgen > docs/cli.md

A test regenerates it and compares with the committed file.
"""

from __future__ import annotations

import typer.main
from typer._click.core import Context  # typer vendors click: its Context renders option types

from .main import app

HEADER = """# Command reference

Generated from the `aicbba` console script by `python -m cli.docgen > docs/cli.md`; a test keeps
it in sync. Every command exits 0 on success, 2 with one `error:` line on stderr for bad input,
and (for runs that can fail to converge) 1 when they did not. Commands that report take `--json`;
`--out FILE` writes the JSON result atomically (never half-written).
"""


def _param_row(p, ctx) -> str:
    is_arg = p.param_type_name == "argument"
    names = f"`{p.name.upper()}`" if is_arg else ", ".join(f"`{o}`" for o in (p.opts + p.secondary_opts))
    kind = "flag" if getattr(p, "is_flag", False) else p.display_type(ctx).strip("<>")
    if getattr(p, "multiple", False):
        kind += ", repeatable"
    default = p.default if not callable(p.default) else None
    shown = "" if default in (None, False, ()) or getattr(p, "is_flag", False) else f"`{default}`"
    text = (getattr(p, "help", None) or "").replace("|", "\\|")
    if is_arg:
        text = ("required: " if p.required else "optional: ") + text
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
    out = []
    for name in sorted(group.commands):
        cmd = group.commands[name]
        path = f"{prefix} {name}".strip()
        out += _walk(path, cmd) if hasattr(cmd, "commands") else [(path, cmd)]
    return out


def render() -> str:
    """The whole reference as markdown."""
    root = typer.main.get_command(app)
    lines = [HEADER]
    for path, cmd in _walk("", root):
        lines += _command(path, cmd)
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    print(render(), end="")
