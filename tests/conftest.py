"""The suite tests this checkout: both packages must import from here, not from another install.

``cli/`` installs as ``aicbba_cli`` (pyproject.toml, setup.py), so a source tree on ``PYTHONPATH``
alone does not provide it: ``pip install -e ".[test]"`` in this checkout does.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    for name, folder in (("aicbba_cli", "cli"), ("aicbba_daemon", "aicbba_daemon")):
        spec = importlib.util.find_spec(name)
        where = Path(spec.origin).resolve().parent if spec is not None and spec.origin else None
        if where != (ROOT / folder).resolve():  # a symlink aicbba_cli -> cli in the checkout is fine
            raise pytest.UsageError(
                f'{name} imports from {where or "nowhere"}, not from {ROOT / folder}: run pip install -e ".[test]" here'
            )
