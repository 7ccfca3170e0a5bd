"""``aicbba solve -a pyvrp`` (its time limit flag, one clear error when the extra is missing) and
``aicbba experiment reference``."""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest
from cli_runs import one_line, run

from aicbba_daemon.core.catalog import FAMILIES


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


@pytest.mark.skipif(importlib.util.find_spec("pyvrp") is None, reason="pyvrp is not installed (pip install '.[pyvrp]')")
def test_experiment_reference_writes_fractions_of_pyvrp_per_family_and_size(tmp_path) -> None:
    r = run(
        "experiment",
        "reference",
        "--out",
        str(tmp_path),
        "--sizes",
        "2x5",
        "--seeds",
        "1",
        "--time-limit",
        "0.05",
        "--json",
    )
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert (tmp_path / "reference.csv").exists() and (tmp_path / "reference.json").exists()
    assert set(doc["metrics"]) == {f"2x5 {f}" for f in (*FAMILIES, "all")}
    every = doc["metrics"]["2x5 all"]
    assert every["n"] == len(FAMILIES)
    for series in ("cbba_h1", "ai_cbba", "ai_cbba_improve"):
        assert every[series]["min"] <= every[series]["median"]
    # the phase never lowers AI-CBBA's score, so neither its median nor its minimum falls
    assert every["ai_cbba_improve"]["min"] >= every["ai_cbba"]["min"] - 1e-9


def test_experiment_reference_refuses_a_bad_size(tmp_path) -> None:
    r = run("experiment", "reference", "--out", str(tmp_path / "x"), "--sizes", "10by50")
    assert r.exit_code == 2 and one_line(r.stderr).startswith("error: --sizes:")
    assert not (tmp_path / "x").exists()
