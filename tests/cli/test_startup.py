"""Start-up stays light: a command loads only what it uses (the times: benchmarks/bench_startup.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "zenoh", "torch", "matplotlib", "msgpack", "cryptography", "typer.rich_utils", "pydantic")
COMMAND_MODULES = tuple(f"aicbba_cli.{m}" for m in ("solve", "daemon", "learned", "scenario", "deploy", "experiments"))


def loaded_after(code: str, watched: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``watched`` modules loaded once ``code`` ran in a fresh interpreter."""
    probe = f"{code}\nimport sys, json\nprint(json.dumps([m for m in {watched!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_console_script_loads_nothing_heavy():
    assert loaded_after("import aicbba_cli.main") == []


def test_solve_loads_numpy_and_msgpack_but_not_scipy_zenoh_torch_rich_help_or_pydantic():
    """The bundled scenario on the full topology needs no graph analysis, hence no scipy; its option
    values are converted by the CLI (``cli/values.py``), not by typer 0.29 through pydantic."""
    code = (
        "import contextlib, io\nfrom aicbba_cli.main import app\nwith contextlib.redirect_stdout(io.StringIO()):\n"
        "    app(['solve', '--json'], standalone_mode=False)"
    )
    assert loaded_after(code) == ["numpy", "msgpack"]  # msgpack: the simulator counts bid bytes


def test_scenario_commands_load_no_pydantic():
    default = ROOT / "aicbba_daemon" / "data" / "default.json"
    for args in (["scenario", "validate", str(default)], ["scenario", "generate", "--agents", "3", "--tasks", "5"]):
        assert "pydantic" not in loaded_after(run_main(*args)), args


def test_an_error_comes_as_one_line():
    cmd = [sys.executable, "-m", "aicbba_cli.main", "solve", "--bogus"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: No such option: --bogus (see aicbba solve --help)"
    ]


def test_the_catalog_is_the_one_home_of_the_names():
    from aicbba_daemon.core import catalog
    from aicbba_daemon.core.generate import FAMILIES, default_scenario_path
    from aicbba_daemon.core.heuristics import HEURISTICS
    from aicbba_daemon.solve import ALGORITHMS

    assert (ALGORITHMS, FAMILIES, HEURISTICS) == (catalog.ALGORITHMS, catalog.FAMILIES, catalog.HEURISTICS)
    assert default_scenario_path().is_file()


def run_main(*args: str) -> str:
    """``aicbba ARGS`` in-process in a probe (its output discarded)."""
    return (
        f"import contextlib, io, sys\nsys.argv = ['aicbba', *{list(args)!r}]\nfrom aicbba_cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
        "    try:\n        main()\n    except SystemExit:\n        pass"
    )


def test_help_lists_the_commands_without_importing_their_modules():
    assert loaded_after(run_main("--help"), COMMAND_MODULES) == []


def test_a_command_imports_its_own_module_only():
    assert loaded_after(run_main("solve", "--help"), COMMAND_MODULES) == ["aicbba_cli.solve"]
    assert loaded_after(run_main("swarm", "--help"), COMMAND_MODULES) == ["aicbba_cli.daemon"]


def test_the_help_lines_of_the_unloaded_commands_are_those_the_loaded_ones_show():
    """``aicbba --help`` from :data:`COMMANDS` alone reads exactly as with every command imported."""
    import contextlib
    import io

    import typer.main

    from aicbba_cli.main import app, full_command

    def root_help(root) -> str:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert root.main(["--help"], prog_name="aicbba", standalone_mode=False) == 0
        return buf.getvalue()

    lazy = typer.main.get_command(app)
    assert not lazy.commands
    assert root_help(lazy) == root_help(full_command())


def every_command(cmd, path="aicbba"):
    """``(path, command)`` for ``cmd`` and every command under it."""
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from every_command(sub, f"{path} {name}")


def test_every_parameter_of_every_command_is_converted_by_the_cli():
    """A parameter typer converted itself would import pydantic on typer 0.29 when its command runs:
    declare str, int, float, Path, a list of one of those, or a flag (``cli/values.py``)."""
    from typer._click import Context

    from aicbba_cli.main import full_command
    from aicbba_cli.values import PlainValue

    left = [
        f"{path} {p.name}"
        for path, cmd in every_command(full_command())
        for p in cmd.get_params(Context(cmd))
        if not isinstance(p, PlainValue)
    ]
    assert left == []


#: Values on which click's types (typer 0.28) and pydantic (typer 0.29) agree, per item type.
SAMPLES = {
    int: ["3", "-2", " 7", "x", "", "1e3"],
    float: ["0.25", "-1", "1e3", "inf", "abc", ""],
    str: ["abc", "-", ""],
    Path: ["out.json", "-", "a/b"],
}


def parsed(cmd, args: list[str], name: str) -> object:
    """The processed value of parameter ``name`` in ``cmd ARGS`` (no callback run), or ``"bad"``."""
    from typer._click.exceptions import UsageError

    try:
        return cmd.make_context(cmd.name, list(args)).params[name]
    except UsageError:
        return "bad"


def as_item(value: object, item: type) -> object:
    """``value`` as the command function receives it: typer 0.28 makes click's path strings Paths later."""
    if isinstance(value, (list, tuple)):
        return tuple(as_item(v, item) for v in value)
    return Path(value) if item is Path and isinstance(value, str) and value != "bad" else value


def required_args(cmd, but) -> list[str]:
    """A valid value for each required parameter of ``cmd`` other than ``but``."""
    args = []
    for q in cmd.params:
        if q.required and q is not but:
            value = "1" if q.plain_item in (int, float) else "x"
            args += [value] if q.param_type_name == "argument" else [q.opts[0], value]
    return args


def test_values_convert_as_typer_converts_them():
    """Each plain option of every command, given each sample, parses to the value typer's own conversion
    gives (the parameter's class without :class:`PlainValue`), or both refuse it."""
    from aicbba_cli.main import full_command
    from aicbba_cli.values import PlainValue

    checked = accepted = 0
    for path, cmd in every_command(full_command()):
        if getattr(cmd, "commands", None):
            continue
        for p in cmd.params:
            if not isinstance(p, PlainValue) or p.plain_item is bool or not p.opts[0].startswith("--"):
                continue
            for sample in SAMPLES[p.plain_item]:
                args = [p.opts[0], sample] * (2 if p.multiple else 1) + required_args(cmd, but=p)
                ours = parsed(cmd, args, p.name)
                plain, p.__class__ = p.__class__, p.__class__.__mro__[2]  # the class typer made it
                try:
                    theirs = parsed(cmd, args, p.name)
                finally:
                    p.__class__ = plain
                assert ours == as_item(theirs, p.plain_item), (path, p.name, sample)
                checked, accepted = checked + 1, accepted + (ours != "bad")
    assert checked > 400 and accepted > 300


def test_values_are_refused_with_clicks_messages_on_every_typer_version():
    from aicbba_cli.values import convert_item

    assert convert_item(int, " 7") == 7 and convert_item(float, "1e3") == 1000.0
    assert convert_item(Path, "-") == Path("-") and convert_item(bool, "yes") is True
    cmd = [sys.executable, "-m", "aicbba_cli.main", "solve", "--delay", "1.0"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.splitlines() == [
        "error: Invalid value for '--delay': '1.0' is not a valid int."
    ]
