"""Start-up stays light: a command loads only what it uses (the times: benchmarks/bench_startup.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "zenoh", "torch", "matplotlib", "msgpack", "cryptography", "typer.rich_utils")
COMMAND_MODULES = tuple(f"aicbba_cli.{m}" for m in ("solve", "daemon", "learned", "scenario", "deploy", "experiments"))


def loaded_after(code: str, watched: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``watched`` modules loaded once ``code`` ran in a fresh interpreter."""
    probe = f"{code}\nimport sys, json\nprint(json.dumps([m for m in {watched!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_console_script_loads_nothing_heavy():
    assert loaded_after("import aicbba_cli.main") == []


def test_solve_loads_numpy_and_msgpack_but_not_scipy_zenoh_torch_or_rich_help():
    """The bundled scenario on the full topology needs no graph analysis, hence no scipy."""
    code = (
        "import contextlib, io\nfrom aicbba_cli.main import app\nwith contextlib.redirect_stdout(io.StringIO()):\n"
        "    app(['solve', '--json'], standalone_mode=False)"
    )
    assert loaded_after(code) == ["numpy", "msgpack"]  # msgpack: the simulator counts bid bytes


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
