"""Issue 11, ``swarm run``: a schedule that cannot happen is refused, an implicit size is said in
one line, a swarm larger than the machine can hold is refused unless ``--max-agents`` allows it,
and ``--weights`` reaches the agents it spawns (or is refused where it cannot)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_runs import run  # tests/cli is on sys.path (pytest prepend)

import aicbba_cli.swarm_checks as checks
from aicbba_daemon.learned import WEIGHTS_ENV
from aicbba_daemon.learned.gcn import DEFAULT_WEIGHTS, HEURISTICS, load_weights, save_weights

ROOT = Path(__file__).resolve().parents[2]


def lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.strip()]


@pytest.mark.parametrize(
    "args, named",
    [
        (("--resume", "a1@1"), "resume"),
        (("--kill", "a1@2", "--restart", "a1@1"), "restart"),
        (("--restart", "a1@1"), "restart"),
    ],
)
def test_a_schedule_that_cannot_happen_is_refused(args, named: str) -> None:
    """``--resume a1@1`` without a hang and a restart scheduled before its kill were accepted."""
    res = run("swarm", "run", *args)
    assert res.exit_code == 2
    (line,) = lines(res.stderr)
    assert line.startswith("error: ") and named in line and "a1@1" in line


def test_tasks_without_agents_says_how_many_agents(monkeypatch: pytest.MonkeyPatch) -> None:
    """``--tasks 5`` alone used to pick 4 agents silently; now one warning line says so (the size
    check that follows refuses here, so nothing is spawned)."""
    res = run("swarm", "run", "--tasks", "5", "--max-agents", "1")
    assert res.exit_code == 2
    warning, error = lines(res.stderr)
    assert warning == "warning: --tasks 5 without --agents: generating 4 agents (the default)"
    assert error.startswith("error: --max-agents:") and "4 agents" in error


def test_a_swarm_larger_than_the_memory_is_refused_unless_allowed(monkeypatch: pytest.MonkeyPatch) -> None:
    """With 1 GB available (60 MB per agent, 80% usable: room for 13) 50 agents are refused with
    the figures and the override; ``--max-agents`` overrides in both directions; ``--no-spawn``
    spawns nothing, so it is not limited."""
    monkeypatch.setattr(checks, "available_memory", lambda: 2**30)
    assert checks.machine_capacity() == 13
    with pytest.raises(Exception) as info:
        checks.check_size(50, True, None)
    assert info.value.exit_code == 2
    checks.check_size(13, True, None)
    checks.check_size(50, True, 50)
    checks.check_size(50, False, None)
    res = run("swarm", "run", "--agents", "50", "--tasks", "2")
    (line,) = lines(res.stderr)[-1:]
    assert res.exit_code == 2 and line.startswith("error: --agents: 50 agent processes need about 2.9 GB")
    assert "room for about 13" in line and "--max-agents 50" in line


def test_agents_100000_is_refused_before_anything_is_spawned() -> None:
    """On the real machine: no scenario holds 100000 agents (and no machine 100000 agent daemons)."""
    res = run("swarm", "run", "--agents", "100000", "--tasks", "2")
    assert res.exit_code == 2 and lines(res.stderr)[-1].startswith("error: --agents: must be at most 2000")


@pytest.mark.parametrize(
    "args, says",
    [
        (("--weights", str(DEFAULT_WEIGHTS)), "only with -a ai-cbba"),
        (
            ("-a", "ai-cbba", "--no-spawn", "-e", "tcp/127.0.0.1:9", "--weights", str(DEFAULT_WEIGHTS)),
            "only for agents",
        ),
        (("-a", "ai-cbba", "--weights", "/nonexistent.npz"), "no such file"),
    ],
)
def test_weights_refused_where_it_cannot_apply(args, says: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    res = run("swarm", "run", *args)
    assert res.exit_code == 2
    (line,) = lines(res.stderr)
    assert line.startswith("error: --weights:") and says in line
    assert WEIGHTS_ENV not in os.environ


def _biased_weights(tmp_path: Path, favour: str) -> Path:
    """A copy of the shipped weights whose output bias makes ``favour`` the predicted best."""
    w = load_weights(DEFAULT_WEIGHTS)
    arrays = dict(w.arrays)
    bias = arrays["out_b"].copy()
    bias[HEURISTICS.index(favour)] += 1e3
    arrays["out_b"] = bias
    path = tmp_path / "biased.npz"
    save_weights(path, arrays, {k: v for k, v in w.meta.items() if k != "feature_version"})
    return path


def test_solve_and_swarm_weights_give_the_biased_choice(tmp_path: Path) -> None:
    """In process: ``solve --weights`` with weights biased towards H3 chooses H3."""
    path = _biased_weights(tmp_path, "H3")
    res = run("solve", "-a", "ai-cbba", "--weights", str(path), "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["heuristic"] == "H3"
    assert np.isfinite(list(json.loads(res.stdout)["predictions"].values())).all()


@pytest.mark.zenoh
def test_swarm_run_weights_reach_every_spawned_agent(tmp_path: Path) -> None:
    """A real swarm with weights biased towards the heuristic the shipped ones do not pick: the
    orchestrator and every agent use them (agents on other weights would disagree on the heuristic
    and the run would fail), so the result reports that heuristic."""
    shipped = json.loads(run("solve", "-a", "ai-cbba", "--json").stdout)["heuristic"]
    favour = next(h for h in HEURISTICS if h != shipped)
    path = _biased_weights(tmp_path, favour)
    env = {k: v for k, v in os.environ.items() if k != WEIGHTS_ENV}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "aicbba_cli.main",
            "swarm",
            "run",
            "-a",
            "ai-cbba",
            "--weights",
            str(path),
            "--json",
            "--timeout",
            "60",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["heuristic"] == favour and result["converged"]


def test_swarm_out_on_a_directory_and_table2_out_on_a_file_stop_before_any_run(tmp_path: Path) -> None:
    """``swarm run -o DIR`` used to fail only after the whole run (IsADirectoryError), and
    ``experiment table2 -o FILE`` with FileExistsError: both are one line, exit 2, nothing spawned."""
    res = run("swarm", "run", "-o", str(tmp_path))
    assert res.exit_code == 2
    assert lines(res.stderr) == [f"error: --out: {tmp_path} is a directory (expected a file name)"]
    f = tmp_path / "t.json"
    f.write_text("{}")
    res = run("experiment", "table2", "-o", str(f), "--runs", "1")
    assert res.exit_code == 2 and lines(res.stderr) == [f"error: --out: {f} is a file (expected a directory)"]
