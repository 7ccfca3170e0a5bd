"""Tests of the core CLI: ``aicbba solve`` and ``aicbba scenario generate|validate``.

Mostly in-process through ``typer.testing.CliRunner`` on ``aicbba_cli.main.app`` (stdout and stderr
apart), plus real subprocess runs of the installed ``aicbba`` console script.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from aicbba_cli.main import app
from aicbba_daemon.core.generate import FAMILIES, default_scenario_path
from aicbba_daemon.core.validate import load_scenario

RESULT_KEYS = {
    "scenario",
    "algorithm",
    "heuristic",
    "assignment",
    "score",
    "total_distance",
    "average_distance",
    "tasks_assigned",
    "converged",
    "conflicts",
    "metrics",
}
METRIC_KEYS = {"rounds", "messages_sent", "messages_dropped", "bytes_sent", "wall_s", "time_to_converge_s"}
TIMING_KEYS = ("wall_s", "time_to_converge_s")


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def run(runner: CliRunner, *args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def one_error_line(stderr: str) -> str:
    """The single line of stderr (fails if there are zero or several)."""
    lines = stderr.strip("\n").splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {stderr!r}"
    return lines[0]


def without_timing(result: dict[str, Any]) -> dict[str, Any]:
    r = dict(result)
    r["metrics"] = {k: v for k, v in r["metrics"].items() if k not in TIMING_KEYS}
    if "improve" in r["metrics"]:  # the improvement phase's own time
        r["metrics"]["improve"] = {k: v for k, v in r["metrics"]["improve"].items() if k not in TIMING_KEYS}
    return r


def base() -> dict[str, Any]:
    return {
        "version": 1,
        "name": "base",
        "agents": [{"id": "a0", "start": [0, 0], "energy": 100.0}, {"id": "a1", "start": [5, 5], "end": [5, 5]}],
        "tasks": [{"id": "t0", "position": [1, 2], "reward": 10.0}, {"id": "t1", "position": [3, 4], "reward": 20.0}],
    }


def broken(fn) -> str:
    doc = base()
    fn(doc)
    return json.dumps(doc)


def _pop(d: dict, k: str) -> None:
    del d[k]


#: (case, scenario text, field the one-line error must name)
MALFORMED = [
    ("duplicate agent id", broken(lambda d: d["agents"][1].update(id="a0")), "agents[1].id"),
    ("duplicate task id", broken(lambda d: d["tasks"][1].update(id="t0")), "tasks[1].id"),
    ("NaN", '{"version": 1, "agents": [{"id": "a", "start": [NaN, 0]}], "tasks": []}', "agents[0].start[0]"),
    ("Infinity", broken(lambda d: d["agents"][0].update(energy=math.inf)), "agents[0].energy"),
    ("negative reward", broken(lambda d: d["tasks"][0].update(reward=-3)), "tasks[0].reward"),
    ("negative energy", broken(lambda d: d["agents"][0].update(energy=-1)), "agents[0].energy"),
    ("mixed 2-D/3-D", broken(lambda d: d["tasks"][1].update(position=[3, 4, 5])), "tasks[1].position"),
    ("unknown version", broken(lambda d: d.update(version=7)), "version"),
    ("missing version", broken(lambda d: _pop(d, "version")), "version"),
    ("unknown field", broken(lambda d: d["agents"][0].update(enrgy=d["agents"][0].pop("energy"))), "agents[0].enrgy"),
    ("string position", broken(lambda d: d["tasks"][0].update(position="1,2")), "tasks[0].position"),
    ("boolean reward", broken(lambda d: d["tasks"][0].update(reward=True)), "tasks[0].reward"),
    ("missing start", broken(lambda d: _pop(d["agents"][0], "start")), "agents[0].start"),
    ("missing reward", broken(lambda d: _pop(d["tasks"][1], "reward")), "tasks[1].reward"),
    ("huge integer", broken(lambda d: d["agents"][0].update(energy=10**400)), "agents[0].energy"),
    ("invalid JSON", '{"version": 1, "agents": [', "scenario"),
]


# --------------------------------------------------------------------------- solve


def test_solve_without_file_uses_bundled_default_and_prints_table(runner: CliRunner) -> None:
    """``aicbba solve`` with no FILE solves the bundled default scenario and prints a table with
    one row per agent and a summary line, exit 0, nothing on stderr."""
    res = run(runner, "solve")
    assert res.exit_code == 0, res.stderr
    scn = load_scenario(default_scenario_path())
    for aid in scn.agent_ids:
        assert aid in res.stdout
    assert "agent" in res.stdout and "distance" in res.stdout
    assert "score" in res.stdout and "converged yes" in res.stdout
    assert res.stderr == ""


def test_solve_json_prints_the_contract_result(runner: CliRunner) -> None:
    """``--json`` prints only the contract's result document: every required key and metric, an
    assignment listing every agent of the default scenario, consistent counts."""
    res = run(runner, "solve", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert RESULT_KEYS <= set(doc)
    assert METRIC_KEYS <= set(doc["metrics"])
    scn = load_scenario(default_scenario_path())
    assert doc["scenario"] == scn.name == "default"
    assert doc["algorithm"] == "cbba" and doc["heuristic"] == "H1"
    assert list(doc["assignment"]) == list(scn.agent_ids)
    assert doc["tasks_assigned"] == sum(len(v) for v in doc["assignment"].values())
    assert doc["average_distance"] == pytest.approx(doc["total_distance"] / scn.n_agents)
    assert doc["converged"] is True and doc["conflicts"] == 0
    m = doc["metrics"]
    assert m["rounds"] >= 1 and m["messages_sent"] > 0 and m["messages_dropped"] == 0 and m["bytes_sent"] > 0
    assert m["wall_s"] >= m["time_to_converge_s"] > 0


@pytest.mark.parametrize(
    "algorithm, heuristic", [("cbba", "H3"), ("icba", "H2"), ("greedy", "H4"), ("prim", None), ("exact", None)]
)
def test_solve_json_for_each_algorithm(
    runner: CliRunner, algorithm: str, heuristic: str | None, tmp_path: Path
) -> None:
    """Each algorithm answers ``--json`` with its own name and a parseable contract result
    (``-H`` only where the algorithm bids with a heuristic: prim and exact refuse it)."""
    res = run(runner, "solve", "--algorithm", algorithm, *(("--heuristic", heuristic) if heuristic else ()), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert RESULT_KEYS <= set(doc) and doc["algorithm"] == algorithm
    assert "wall_s" in doc["metrics"]


def test_solve_out_writes_the_same_json(runner: CliRunner, tmp_path: Path) -> None:
    """``--out FILE`` writes exactly the JSON that ``--json`` prints in the same run, and a run with
    ``--out`` alone writes the same result (apart from timings) while still printing the table."""
    out = tmp_path / "res.json"
    res = run(runner, "solve", "--json", "--out", str(out), "--topology", "ring", "--drop", "0.2", "--seed", "3")
    assert res.exit_code == 0, res.stderr
    assert json.loads(out.read_text()) == json.loads(res.stdout)
    assert out.read_text().strip() == res.stdout.strip()
    out2 = tmp_path / "res2.json"
    res2 = run(runner, "solve", "--out", str(out2), "--topology", "ring", "--drop", "0.2", "--seed", "3")
    assert res2.exit_code == 0
    assert "converged" in res2.stdout  # the table, not JSON
    assert without_timing(json.loads(out2.read_text())) == without_timing(json.loads(out.read_text()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res.json", "res2.json"]  # no temp files left


@pytest.mark.parametrize("case, text, field", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_solve_malformed_scenario_exits_2_with_one_line(
    runner: CliRunner, tmp_path: Path, case: str, text: str, field: str
) -> None:
    """A malformed scenario file gives exit code 2, exactly one line on stderr naming the field,
    nothing on stdout and no ``--out`` file."""
    src = tmp_path / "bad.json"
    src.write_text(text)
    out = tmp_path / "res.json"
    res = run(runner, "solve", str(src), "--json", "--out", str(out))
    assert res.exit_code == 2
    line = one_error_line(res.stderr)
    assert field in line and line.startswith("error:")
    assert res.stdout == ""
    assert not out.exists()


@pytest.mark.parametrize("case, text, field", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_validate_malformed_scenario_exits_2_with_one_line(
    runner: CliRunner, tmp_path: Path, case: str, text: str, field: str
) -> None:
    """``scenario validate`` rejects the same files the same way: exit 2, one stderr line naming
    the field (with ``--json`` too)."""
    src = tmp_path / "bad.json"
    src.write_text(text)
    for extra in ([], ["--json"]):
        res = run(runner, "scenario", "validate", str(src), *extra)
        assert res.exit_code == 2
        assert field in one_error_line(res.stderr)


@pytest.mark.parametrize(
    "args, option",
    [
        (["--algorithm", "bogus"], "--algorithm"),
        (["--heuristic", "H9"], "--heuristic"),
        (["--topology", "mesh"], "--topology"),
        (["--topology", "geometric:far"], "--topology"),
        (["--drop", "1.5"], "--drop"),
        (["--drop", "-0.1"], "--drop"),
        (["--delay", "-1"], "--delay"),
    ],
)
def test_solve_bad_option_exits_2_naming_it(runner: CliRunner, tmp_path: Path, args: list[str], option: str) -> None:
    """A bad option value gives exit 2 with one line on stderr naming the option, and no --out."""
    out = tmp_path / "res.json"
    res = run(runner, "solve", *args, "--out", str(out))
    assert res.exit_code == 2
    line = one_error_line(res.stderr)
    assert line.startswith(f"error: {option}:"), line
    assert not out.exists()


def test_solve_bad_max_rounds_names_the_option(runner: CliRunner) -> None:
    """``--max-rounds 0`` is refused with exit 2 and a line naming ``--max-rounds`` as typed."""
    res = run(runner, "solve", "--max-rounds", "0")
    assert res.exit_code == 2
    assert one_error_line(res.stderr).startswith("error: --max-rounds:")


def test_solve_usage_errors_give_one_line(runner: CliRunner) -> None:
    """Errors click itself detects (``--drop abc``, not a number; an unknown option) also give
    exit 2 and one line on stderr naming the option, as the contract asks."""
    res = run(runner, "solve", "--drop", "abc")
    assert res.exit_code == 2
    assert "--drop" in one_error_line(res.stderr)
    res = run(runner, "solve", "--no-such-option")
    assert res.exit_code == 2
    assert "--no-such-option" in one_error_line(res.stderr)


def test_solve_out_into_missing_directory_fails_cleanly(runner: CliRunner, tmp_path: Path) -> None:
    """``--out`` into a directory that does not exist gives exit 2, one line naming --out, and
    creates nothing."""
    target = tmp_path / "nope" / "res.json"
    res = run(runner, "solve", "--out", str(target))
    assert res.exit_code == 2
    assert "--out" in one_error_line(res.stderr)
    assert not target.parent.exists()


def test_solve_missing_file_exits_2(runner: CliRunner, tmp_path: Path) -> None:
    """A FILE that does not exist gives exit 2 and one line naming the file."""
    res = run(runner, "solve", str(tmp_path / "absent.json"))
    assert res.exit_code == 2
    assert "absent.json" in one_error_line(res.stderr)


# --------------------------------------------------------------------------- scenario generate / validate


@pytest.mark.parametrize("family", FAMILIES)
def test_generate_every_family_validates(runner: CliRunner, tmp_path: Path, family: str) -> None:
    """``scenario generate --family F -o FILE`` writes a file that ``scenario validate`` accepts,
    in text and ``--json`` form, with the requested sizes; ``solve`` then runs on it."""
    f = tmp_path / f"{family}.json"
    res = run(
        runner, "scenario", "generate", "--agents", "3", "--tasks", "5", "--seed", "9", "--family", family, "-o", str(f)
    )
    assert res.exit_code == 0, res.stderr
    assert f.is_file() and res.stdout == ""
    assert json.loads(f.read_text())["meta"] == {"family": family, "seed": 9}
    val = run(runner, "scenario", "validate", str(f))
    assert val.exit_code == 0 and "valid" in val.stdout
    js = run(runner, "scenario", "validate", str(f), "--json")
    assert js.exit_code == 0
    info = json.loads(js.stdout)
    assert info["valid"] is True and info["agents"] == 3 and info["tasks"] == 5 and info["dim"] == 2
    solved = run(runner, "solve", str(f), "--json")
    assert solved.exit_code == 0 and json.loads(solved.stdout)["scenario"] == f"{family}-3x5-s9"


def test_generate_same_seed_same_bytes(runner: CliRunner, tmp_path: Path) -> None:
    """The same arguments give byte-identical files (and the same text on stdout); another seed
    gives a different file."""
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    for path, seed in ((a, "5"), (b, "5"), (c, "6")):
        assert (
            run(
                runner, "scenario", "generate", "--family", "hetero", "--seed", seed, "--dim", "3", "-o", str(path)
            ).exit_code
            == 0
        )
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    stdout = run(runner, "scenario", "generate", "--family", "hetero", "--seed", "5", "--dim", "3")
    assert stdout.stdout.encode() == a.read_bytes()


def test_generate_into_missing_directory_fails_and_writes_nothing(runner: CliRunner, tmp_path: Path) -> None:
    """``-o`` into a missing directory: exit 2, one line on stderr, no directory or file created."""
    target = tmp_path / "missing" / "s.json"
    res = run(runner, "scenario", "generate", "-o", str(target))
    assert res.exit_code == 2
    one_error_line(res.stderr)
    assert not target.parent.exists()
    assert list(tmp_path.iterdir()) == []


def test_generate_bad_family_exits_2(runner: CliRunner) -> None:
    """An unknown family gives exit 2 and one line naming --family."""
    res = run(runner, "scenario", "generate", "--family", "spiral")
    assert res.exit_code == 2
    assert one_error_line(res.stderr).startswith("error: --family:")


@pytest.mark.parametrize(
    "args, option", [(["--agents", "0"], "--agents"), (["--tasks", "-1"], "--tasks"), (["--dim", "4"], "--dim")]
)
def test_generate_bad_size_names_the_option(runner: CliRunner, args: list[str], option: str) -> None:
    """Out-of-range generator options give exit 2 with one line naming the option as typed."""
    res = run(runner, "scenario", "generate", *args)
    assert res.exit_code == 2
    assert one_error_line(res.stderr).startswith(f"error: {option}:")


# --------------------------------------------------------------------------- the real console script


def console() -> list[str]:
    """The installed console script (falls back to running the CLI module with this Python)."""
    exe = shutil.which("aicbba")
    return [exe] if exe else [sys.executable, "-c", "from aicbba_cli.main import main; main()"]


def test_console_script_solve_json(tmp_path: Path) -> None:
    """The real ``aicbba`` executable: ``solve --json --out`` exits 0, prints the contract result
    and writes the same JSON; a malformed file exits 2 with one stderr line and no traceback."""
    out = tmp_path / "r.json"
    proc = subprocess.run(
        console() + ["solve", "--json", "--out", str(out), "--heuristic", "H2"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert RESULT_KEYS <= set(doc) and METRIC_KEYS <= set(doc["metrics"])
    assert doc["heuristic"] == "H2"
    assert json.loads(out.read_text()) == doc
    bad = tmp_path / "bad.json"
    bad.write_text(MALFORMED[9][1])  # the 'enrgy' typo
    proc = subprocess.run(console() + ["solve", str(bad)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    line = one_error_line(proc.stderr)
    assert "agents[0].enrgy" in line and "did you mean 'energy'" in line
    assert "Traceback" not in proc.stderr


def test_console_script_generate_then_validate(tmp_path: Path) -> None:
    """The real executable generates a scenario file that it then validates (exit 0)."""
    f = tmp_path / "g.json"
    gen = subprocess.run(
        console() + ["scenario", "generate", "--family", "depot", "--seed", "2", "-o", str(f)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert gen.returncode == 0, gen.stderr
    val = subprocess.run(
        console() + ["scenario", "validate", str(f), "--json"], capture_output=True, text=True, timeout=120
    )
    assert val.returncode == 0 and json.loads(val.stdout)["valid"] is True
