"""Issue 11, experiments: a table without ``--json`` (raw JSON only with it), every written file
named (the JSON too), a PNG for every experiment (optimality had none), fig3's scatter normalised."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_runs import run  # tests/cli is on sys.path (pytest prepend)

pytest.importorskip("matplotlib")


@pytest.mark.parametrize(
    "name, args, header, more",
    [
        ("fig3", ("-n", "2"), "Pearson r", []),
        ("optimality", ("--per-family", "1"), "exact mean", []),
        ("live", ("--size", "3x8", "--streams", "1", "--events", "3"), "Replan policies", ["live_frames.png"]),
    ],
)
def test_experiment_prints_a_table_and_names_every_file(tmp_path: Path, name: str, args, header: str, more) -> None:
    res = run("experiment", name, "--out", str(tmp_path), *args)
    assert res.exit_code == 0, res.stderr
    with pytest.raises(json.JSONDecodeError):
        json.loads(res.stdout)
    assert header in res.stdout
    files = [f"{name}.csv", f"{name}.json", f"{name}.png", *more]
    assert all(str(tmp_path / f) in res.stdout for f in files), res.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)
    assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    as_json = run("experiment", name, "--out", str(tmp_path), "--json", *args)
    doc = json.loads(as_json.stdout)
    assert sorted(Path(f).name for f in doc["files"]) == sorted(files) and doc["metrics"]


def test_fig3_rows_carry_the_mission_scale_the_scatter_divides_by(tmp_path: Path) -> None:
    """The scatter plots score / total reward, so the CSV carries the total reward of each row."""
    assert run("experiment", "fig3", "--out", str(tmp_path), "-n", "2").exit_code == 0
    header, *rows = (tmp_path / "fig3.csv").read_text().splitlines()
    assert "total_reward" in header.split(",") and len(rows) == 2
    scale = [float(r.split(",")[header.split(",").index("total_reward")]) for r in rows]
    assert all(s > 0 for s in scale)


def test_the_experiment_group_help_lists_table2() -> None:
    """The group's own description (in ``aicbba --help``) used to say only figures 3-5 and optimality."""
    from aicbba_cli.learned import experiment_app

    assert "Table II" in (experiment_app.info.help or "")
    assert "table2" in run("experiment", "--help").stdout


def test_live_compares_the_policies_on_the_same_streams_and_every_event_checks(tmp_path: Path) -> None:
    """Each policy runs the same events; every event converged conflict-free and feasible; the
    churn ratio of full to itself is 1 and the score ratio 1 (the measure is relative to full)."""
    res = run(
        "experiment", "live", "--out", str(tmp_path), "--json", "--size", "4x10", "--streams", "2", "--events", "4"
    )
    assert res.exit_code == 0, res.stderr
    metrics = json.loads(res.stdout)["metrics"]
    assert set(metrics) == {"keep", "last:1", "last:2", "full"}
    assert all(v["all_ok"] and v["events"] == 8 for v in metrics.values())
    assert metrics["full"]["mean_score_vs_full"] == 1.0
    rows = json.loads((tmp_path / "live.json").read_text())
    assert rows == metrics
    bad = run("experiment", "live", "--out", str(tmp_path), "--size", "4", "--streams", "1")
    assert bad.exit_code == 2 and "--size" in bad.stderr
