"""The docs stay true: the command reference is regenerated and compared, the quick start is what CI runs."""

import re
from pathlib import Path

from cli.docgen import render

ROOT = Path(__file__).resolve().parents[2]


def test_command_reference_is_up_to_date():
    """docs/cli.md equals what `python -m cli.docgen` renders from the console script now."""
    assert (ROOT / "docs" / "cli.md").read_text() == render(), "run: python -m cli.docgen > docs/cli.md"


def test_ci_runs_the_readme_test_command():
    """The README's second quick-start command is the last command of .ci/run, verbatim."""
    blocks = re.findall(r"```bash\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    main_job, test_cmd = blocks[0].strip(), blocks[1].strip()
    assert main_job.startswith("pip install .") and "aicbba" in main_job
    ci_lines = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith("#")]
    assert ci_lines[-1].strip() == test_cmd


def test_every_doc_link_in_the_readme_exists():
    """Every docs/*.md the README links to is a real file."""
    for link in re.findall(r"\]\((docs/[^)]+\.md)\)", (ROOT / "README.md").read_text()):
        assert (ROOT / link).is_file(), link
