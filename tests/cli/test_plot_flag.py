"""``--plot FILE.png`` on ``solve`` and ``swarm run``, ``live_frames.png`` of ``experiment live``
(issue 18, item 8): the map is an extra file, the result is the same with or without it, and a
flag that cannot work is one line, exit 2, before any work (nothing written)."""

from __future__ import annotations

import json
import os
import secrets
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

import aicbba_daemon.experiments.plot as plot_module
from aicbba_daemon.core.generate import generate

pytest.importorskip("matplotlib")
ROOT = Path(__file__).resolve().parents[2]
TIMINGS = ("wall_s", "time_to_converge_s")


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (asserting the signature and the chunk)."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", head
    return struct.unpack(">II", head[16:24])


def without_timings(text: str) -> dict:
    """The result JSON with its wall-clock timings (at any depth) left out."""

    def strip(obj):
        if isinstance(obj, dict):
            return {k: strip(v) for k, v in obj.items() if k not in TIMINGS}
        return obj

    return strip(json.loads(text))


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "s.json"
    path.write_text(generate("hetero", 4, 10, seed=1).dumps())
    return path


def test_solve_plot_writes_the_map_and_leaves_the_result_alone(tmp_path: Path, scenario: Path) -> None:
    """A PNG of a sensible size; stdout's JSON is the one without ``--plot`` (timings aside); the
    map's path is said on stderr, and is the only extra line there."""
    png = tmp_path / "map.png"
    plain = run("solve", str(scenario), "--json")
    res = run("solve", str(scenario), "--json", "--plot", str(png))
    assert res.exit_code == plain.exit_code == 0, res.stderr
    assert without_timings(res.stdout) == without_timings(plain.stdout)
    assert one_line(res.stderr) == f"map: {png}"
    width, height = png_size(png)
    assert 800 <= width <= 2000 and 600 <= height <= 1500
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png", "s.json"]  # no temporary left


@pytest.mark.parametrize(
    "target, problem",
    [
        ("map.jpg", "must end in .png (got 'map.jpg')"),
        ("missing/map.png", "does not exist"),
        ("folder", "is a directory"),
    ],
)
def test_a_bad_plot_path_is_one_line_before_any_work(
    tmp_path: Path, scenario: Path, monkeypatch: pytest.MonkeyPatch, target: str, problem: str
) -> None:
    (tmp_path / "folder").mkdir()
    monkeypatch.setattr("aicbba_daemon.solve.solve", _no_work)
    res = run("solve", str(scenario), "--plot", str(tmp_path / target), "--out", str(tmp_path / "r.json"))
    assert res.exit_code == 2
    line = one_line(res.stderr)
    assert line.startswith("error: --plot: ") and problem in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "s.json"] and res.stdout == ""


@pytest.mark.parametrize("command", [("solve", "{s}"), ("swarm", "run", "{s}")])
def test_without_matplotlib_plot_names_the_extra_before_any_work(
    tmp_path: Path, scenario: Path, monkeypatch: pytest.MonkeyPatch, command
) -> None:
    """``pyplot()`` gives None (matplotlib absent): exit 2, one line naming the plot extra; no
    allocation ran, no agent was spawned, nothing was written."""
    monkeypatch.setattr(plot_module, "pyplot", lambda: None)
    monkeypatch.setattr("aicbba_daemon.solve.solve", _no_work)
    monkeypatch.setattr("aicbba_daemon.daemon.orchestrator.run_swarm", _no_work)
    args = [a.format(s=scenario) for a in command]
    res = run(*args, "--plot", str(tmp_path / "map.png"), "--out", str(tmp_path / "r.json"))
    assert res.exit_code == 2
    assert one_line(res.stderr) == (
        'error: --plot: needs matplotlib, the "plot" extra (pip install ".[plot]" in the aicbba checkout)'
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_a_map_that_cannot_be_written_at_the_end_is_exit_4_with_the_result_printed(
    tmp_path: Path, scenario: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A full disk found only when saving: the result is still on stdout (and in ``--out``), one
    error line, exit 4 (as for a result that cannot be written)."""

    def full(fig, path, dpi=110):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plot_module, "save_png", full)
    res = run("solve", str(scenario), "--json", "--plot", str(tmp_path / "map.png"), "-o", str(tmp_path / "r.json"))
    assert res.exit_code == 4
    assert one_line(res.stderr) == f"error: --plot: cannot write {tmp_path / 'map.png'} (No space left on device)"
    assert json.loads(res.stdout) == json.loads((tmp_path / "r.json").read_text())
    assert not (tmp_path / "map.png").exists()


def test_experiment_live_frames_are_bounded_and_checked(tmp_path: Path) -> None:
    """``--frames 3`` of 5 events: a 3-panel grid (one row: wider than high); ``--frames 0``: no
    live_frames.png; a bad ``--frames`` or ``--frames-policy`` is one line, exit 2, nothing made."""
    args = ("--size", "3x8", "--streams", "1", "--events", "5")
    res = run("experiment", "live", "-o", str(tmp_path / "a"), *args, "--frames", "3", "--frames-policy", "last:1")
    assert res.exit_code == 0, res.stderr
    width, height = png_size(tmp_path / "a" / "live_frames.png")
    assert width > 2 * height > 400
    assert run("experiment", "live", "-o", str(tmp_path / "b"), *args, "--frames", "0").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["live.csv", "live.json", "live.png"]
    for bad, named in ((("--frames", "25"), "--frames"), (("--frames-policy", "most"), "--frames-policy")):
        res = run("experiment", "live", "-o", str(tmp_path / "c"), *args, *bad)
        assert res.exit_code == 2 and one_line(res.stderr).startswith(f"error: {named}: ")
    assert not (tmp_path / "c").exists()


@pytest.mark.zenoh
def test_swarm_run_plot_is_the_map_of_the_printed_result(tmp_path: Path) -> None:
    """A spawned 3-agent swarm with ``--plot``: the PNG is, pixel for pixel, the map of the result
    it printed (the assignment derived from the agreed state), and stdout is that result alone."""
    from matplotlib.image import imread

    from aicbba_daemon.core.validate import load_scenario
    from aicbba_daemon.experiments.mapplot import map_figure
    from aicbba_daemon.experiments.plot import save_png

    scn_path = tmp_path / "s.json"
    scn_path.write_text(generate("uniform", 3, 8, seed=4).dumps())
    png = tmp_path / "swarm.png"
    args = [str(scn_path), "--json", "--plot", str(png), "--swarm", f"plot-{secrets.token_hex(4)}", "--timeout", "40"]
    proc = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", "swarm", "run", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["converged"] and result["tasks_assigned"] > 0
    assert f"map: {png}" in proc.stderr.splitlines()
    again = save_png(map_figure(load_scenario(scn_path), result), tmp_path / "again.png")
    assert (imread(png) == imread(again)).all()


def _no_work(*args, **kwargs):
    raise AssertionError("the work started although a flag was bad")
