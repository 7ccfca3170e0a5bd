"""``aicbba solve -a pyvrp``: its time limit flag, and one clear error when the extra is missing."""

from __future__ import annotations

import importlib.util
import sys

import pytest
from cli_runs import one_line, run


@pytest.mark.skipif(importlib.util.find_spec("pyvrp") is None, reason="pyvrp is not installed (pip install '.[pyvrp]')")
def test_cli_time_limit_only_with_pyvrp() -> None:
    r = run("solve", "-a", "pyvrp", "--time-limit", "0.1", "--json")
    assert r.exit_code == 0, r.stderr
    r = run("solve", "-a", "exact", "--time-limit", "1")
    assert r.exit_code == 2 and one_line(r.stderr).startswith("error: --time-limit:")
    r = run("solve", "-a", "pyvrp", "--time-limit", "0")
    assert r.exit_code == 2 and "positive" in one_line(r.stderr)


def test_without_pyvrp_the_cli_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyvrp", None)  # import pyvrp now raises ImportError
    r = run("solve", "-a", "pyvrp")
    assert r.exit_code == 2
    line = one_line(r.stderr)
    assert line.startswith("error: --algorithm: pyvrp needs the optional extra") and ".[pyvrp]" in line
    assert r.stdout == ""
