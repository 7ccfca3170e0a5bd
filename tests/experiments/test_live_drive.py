"""``experiment live --drive``: the same arrival stream under each heuristic (AI-CBBA's pick
included) and replan policy while robots drive, in process; its rows, metrics, files and flags."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from aicbba_daemon.experiments.live_drive import live_drive_data, plot_live_drive

ROOT = Path(__file__).resolve().parents[2]


def test_rows_per_stream_heuristic_and_policy_and_their_means(tmp_path):
    data = live_drive_data(
        4, 10, 2, 3, speed=10.0, rate=1.0, seed=3, heuristics=("H1", "auto"), policies=("keep", "full")
    )
    rows = data["rows"]
    assert len(rows) == 2 * 2 * 2 and all(r["ok"] for r in rows)
    assert {r["chosen"] for r in rows if r["heuristic"] == "auto"} <= {"H1", "H2", "H3", "H4"}
    m = data["metrics"]
    assert set(m) == {"H1/keep", "H1/full", "auto/keep", "auto/full"}
    keep = [r for r in rows if r["heuristic"] == "H1" and r["policy"] == "keep"]
    assert m["H1/keep"]["banked"] == pytest.approx(sum(r["banked"] for r in keep) / 2, abs=1e-3)
    assert max(v["banked_vs_best"] for v in m.values()) == 1.0
    assert all(r["done"] + r["undone"] >= 10 and len(r["curve"]) > 1 for r in rows)
    pngs = plot_live_drive(data, tmp_path)
    assert [p.name for p in pngs] == ["live_drive.png"] and pngs[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _cli(tmp_path, *args):
    cmd = [sys.executable, "-m", "aicbba_cli.main", "experiment", "live", "--out", str(tmp_path / "o"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_the_command_writes_its_files_and_refuses_bad_flags(tmp_path):
    run = _cli(
        tmp_path, "--size", "3x6", "--streams", "1", "--events", "2", "--drive", "10", "--heuristics", "H2", "--json"
    )
    assert run.returncode == 0, run.stderr
    files = json.loads(run.stdout)["files"]
    assert [Path(f).name for f in files][:2] == ["live_drive.csv", "live_drive.json"]
    for flags, field in (
        (["--drive", "0"], "drive"),
        (["--drive", "5", "--rate", "-1"], "rate"),
        (["--heuristics", "H9"], "heuristics"),
        (["--drive", "5", "--policies", "keep,most"], "policies"),
        (["--swarm"], "swarm"),
        (["--policies", "keep"], "policies"),
    ):
        bad = _cli(tmp_path / field, *flags)
        assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith(f"error: --{field}"), bad.stderr
        assert not (tmp_path / field / "o").exists()
