"""Issue 11, experiments: a table without ``--json`` (raw JSON only with it), every written file
named (the JSON too), a PNG for every experiment (optimality had none), fig3's scatter normalised."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_runs import run  # tests/cli is on sys.path (pytest prepend)

pytest.importorskip("matplotlib")


@pytest.mark.parametrize(
    "name, args, header",
    [
        ("fig3", ("-n", "2"), "Pearson r"),
        ("optimality", ("--per-family", "1"), "exact mean"),
    ],
)
def test_experiment_prints_a_table_and_names_every_file(tmp_path: Path, name: str, args, header: str) -> None:
    res = run("experiment", name, "--out", str(tmp_path), *args)
    assert res.exit_code == 0, res.stderr
    with pytest.raises(json.JSONDecodeError):
        json.loads(res.stdout)
    assert header in res.stdout
    files = [f"{name}.csv", f"{name}.json", f"{name}.png"]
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
