"""Start-up stays light: a command loads only what it uses (issue 10; the times are benchmarks)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "zenoh", "torch", "matplotlib", "msgpack", "cryptography", "typer.rich_utils")


def loaded_after(code: str) -> list[str]:
    """The heavy modules loaded once ``code`` ran in a fresh interpreter."""
    probe = f"{code}\nimport sys, json\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_console_script_loads_nothing_heavy():
    assert loaded_after("import cli.main") == []


def test_solve_loads_numpy_and_msgpack_but_not_scipy_zenoh_torch_or_rich_help():
    """The bundled scenario on the full topology needs no graph analysis, hence no scipy."""
    code = (
        "import contextlib, io\nfrom cli.main import app\nwith contextlib.redirect_stdout(io.StringIO()):\n"
        "    app(['solve', '--json'], standalone_mode=False)"
    )
    assert loaded_after(code) == ["numpy", "msgpack"]  # msgpack: the simulator counts bid bytes


def test_an_error_still_comes_as_one_line_after_the_lazy_patch():
    out = subprocess.run(
        [sys.executable, "-m", "cli.main", "solve", "--bogus"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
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


def test_help_does_not_load_markdown_or_syntax_highlighting_yet_both_still_work():
    """``--help`` renders without markdown_it and pygments (typer imports them for markdown help
    and pretty tracebacks, neither of which the CLI uses); a later use builds the real classes."""
    code = (
        "import sys\nsys.argv = ['aicbba', '--help']\nfrom cli.main import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "light = [m for m in ('markdown_it', 'pygments', 'rich.markdown', 'rich.traceback') if m in sys.modules]\n"
        "import typer.rich_utils as r\n"
        "md = r._make_rich_text(text='**x**', style='', markup_mode='markdown')\n"
        "import rich.markdown, rich.traceback\n"
        "assert isinstance(md, rich.markdown.Markdown)\n"
        "try:\n    1 / 0\nexcept ZeroDivisionError:\n    assert isinstance(r.Traceback(), rich.traceback.Traceback)\n"
        "print(light, file=sys.stderr)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Usage: aicbba" in out.stdout and out.stderr.strip().splitlines()[-1] == "[]"
