"""``aicbba model info``: what ships, and which kernel runs the selector's SGA rollouts."""

from __future__ import annotations

import json
import os

import pytest
from cli_runs import run

from aicbba_daemon.algorithms import sga


def test_model_info_describes_the_shipped_weights() -> None:
    res = run("model", "info", "--json")
    assert res.exit_code == 0
    info = json.loads(res.stdout)
    assert info["architecture"]["conv"] == [32, 16, 8] and info["architecture"]["outputs"] == 4
    assert info["feature_version"] == 2 and info["bytes"] > 0


def test_model_info_says_which_kernel_runs_the_rollouts(monkeypatch: pytest.MonkeyPatch) -> None:
    """The C kernel where it was built, else the numpy one (and why), in the text and in --json."""
    if sga.NATIVE is None and os.environ.get("CI", "").lower() not in ("1", "true", "yes"):
        pytest.skip("the C kernel (_sga.c) did not build here: pip install -e . needs a C compiler")
    assert sga.NATIVE is not None, "the C kernel is not built: pip install -e . needs a C compiler"
    assert json.loads(run("model", "info", "--json").stdout)["rollout_kernel"] == "c"
    assert "SGA rollouts on the C kernel" in run("model", "info").stdout
    monkeypatch.setattr(sga, "NATIVE", None)
    assert json.loads(run("model", "info", "--json").stdout)["rollout_kernel"] == "numpy"
    assert "numpy kernel (same results, slower: no C compiler" in run("model", "info").stdout
