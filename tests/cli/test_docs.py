"""The docs stay true: the command reference is regenerated and compared, the quick start is what CI runs."""

import re
from pathlib import Path

from aicbba_cli.docgen import render

ROOT = Path(__file__).resolve().parents[2]


def test_command_reference_is_up_to_date():
    """docs/cli.md equals what `python -m aicbba_cli.docgen` renders from the console script now."""
    assert (ROOT / "docs" / "cli.md").read_text() == render(), "run: python -m aicbba_cli.docgen > docs/cli.md"


def test_ci_runs_the_readme_test_command():
    """The README's second quick-start command is a command of .ci/run, verbatim; after it only
    the same suite on the lowest supported Python, in a venv of its own."""
    blocks = re.findall(r"```bash\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    main_job, test_cmd = blocks[0].strip(), blocks[1].strip()
    assert main_job.startswith("pip install .") and "aicbba" in main_job
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith("#")]
    assert test_cmd in lines
    after = lines[lines.index(test_cmd) + 1 :]
    low_pass = 'PATH="$venv/bin:$PATH" env -u PYTHONPATH "$venv/bin/python" -m pytest \\'
    assert [ln for ln in after if "pytest" in ln] == [low_pass]
    # the only test left out there is the 50-agent load test, which the pass above runs
    assert [ln for ln in after if "--deselect" in ln] == [
        "--deselect tests/daemon/test_swarm_zenoh.py::test_fifty_agents_on_two_cores_converge_without_false_departures"
    ]


def test_every_doc_link_in_the_readme_exists():
    """Every docs/*.md the README links to is a real file."""
    for link in re.findall(r"\]\((docs/[^)]+\.md)\)", (ROOT / "README.md").read_text()):
        assert (ROOT / link).is_file(), link


def _rows(command: str) -> dict[str, list[str]]:
    """The option table of ``## `aicbba COMMAND` `` in docs/cli.md: first option name -> cells."""
    text = (ROOT / "docs" / "cli.md").read_text()
    section = text.split(f"## `aicbba {command}`", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows[cells[0].split("`")[1]] = cells
    return rows


def test_the_reference_shows_every_default_the_help_shows() -> None:
    """Zero defaults were left empty (``0 in (None, False)`` is true in Python) while ``--help``
    shows ``[default: 0.0]``."""
    from aicbba_cli.main import full_command

    def walk(prefix, group):
        for name, cmd in group.commands.items():
            path = f"{prefix} {name}".strip()
            yield from walk(path, cmd) if hasattr(cmd, "commands") else [(path, cmd)]

    checked = 0
    for path, cmd in walk("", full_command()):
        rows = _rows(path)
        for p in cmd.params:
            if p.param_type_name != "option" or p.name == "help" or getattr(p, "is_flag", False):
                continue
            if p.default is None or callable(p.default) or p.default == () or p.default == []:
                continue
            assert rows[p.opts[0]][2] == f"`{p.default}`", (path, p.opts[0])
            checked += 1
    assert checked > 40
    assert _rows("solve")["--drop"][2] == "`0.0`" and _rows("solve")["--seed"][2] == "`0`"


def test_the_reference_marks_required_options_and_lists_the_exit_codes() -> None:
    for name in ("fig3", "fig4", "fig5", "optimality", "table2"):
        assert _rows(f"experiment {name}")["--out"][3].startswith("**required**"), name
    text = (ROOT / "docs" / "cli.md").read_text()
    codes = text.split("## Exit codes", 1)[1].split("\n## ", 1)[0]
    for code in ("0", "1", "2", "3", "4", "129", "130", "143"):
        assert f"\n| {code} | " in codes, code
    assert "verdict" in codes and "AICBBA_WEIGHTS" in text and "umask" in text
