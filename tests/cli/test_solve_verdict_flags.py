"""Issue 11, ``aicbba solve``: the exit code is the verdict's, flags the algorithm would ignore are
refused, ``-`` reads the scenario from stdin, ``--weights`` tries other selector weights, and
scenarios that used to crash (huge numbers) are refused at validation with one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.learned import choose
from aicbba_daemon.learned.gcn import DEFAULT_WEIGHTS


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    """4 agents, 12 tasks; a geometric:40 topology splits it into 3 components."""
    path = tmp_path / "s.json"
    path.write_text(generate("uniform", 4, 12, 0).dumps())
    return path


@pytest.mark.parametrize(
    "args, code",
    [
        ((), 0),
        (("--topology", "geometric:40"), 3),
        (("--topology", "geometric:40", "--max-rounds", "2"), 1),
        (("--max-rounds", "1"), 1),
    ],
)
def test_solve_exits_with_the_verdicts_code(scenario: Path, args: tuple[str, ...], code: int) -> None:
    """0 converged on one component; 3 when every component of a disconnected topology agreed on its
    own; 1 when the round cap stopped the run (it used to exit 0 with "converged NO")."""
    res = run("solve", str(scenario), "--json", *args)
    assert res.exit_code == code, res.stderr
    doc = json.loads(res.stdout)
    assert doc["verdict"]["exit_code"] == code and doc["verdict"]["ok"] == (code == 0)
    if code:
        assert doc["verdict"]["reasons"] and f"(exit {code})" in one_line(res.stderr)
    else:
        assert res.stderr == ""


def test_the_table_output_exits_with_the_verdict_too(scenario: Path) -> None:
    res = run("solve", str(scenario), "--max-rounds", "1")
    assert res.exit_code == 1 and "converged NO" in res.stdout and "not converged" in res.stderr


@pytest.mark.parametrize(
    "args, named",
    [
        (("-a", "ai-cbba", "-H", "H2"), "-H/--heuristic H2"),
        (("-a", "oracle", "-H", "H3"), "-H/--heuristic H3"),
        (("-a", "exact", "-H", "H3"), "-H/--heuristic H3"),
        (("-a", "prim", "-H", "H1"), "-H/--heuristic H1"),
        (("-a", "greedy", "-H", "auto"), "-H/--heuristic auto"),
        (("-a", "greedy", "--topology", "ring", "--drop", "0.5"), "--topology/--drop"),
        (("-a", "prim", "--drop", "0.5", "--delay", "3"), "--drop/--delay"),
        (("-a", "exact", "--seed", "4"), "--seed"),
        (("-a", "greedy", "--max-rounds", "3"), "--max-rounds"),
        (("-a", "cbba", "--weights", str(DEFAULT_WEIGHTS)), "--weights"),
    ],
)
def test_contradictory_flags_are_refused_naming_them(scenario: Path, args: tuple[str, ...], named: str) -> None:
    """A flag the algorithm would not use exits 2 with one line naming it (it used to be ignored)."""
    res = run("solve", str(scenario), *args)
    assert res.exit_code == 2
    assert one_line(res.stderr).startswith(f"error: {named}:")


@pytest.mark.parametrize(
    "args",
    [
        ("-a", "greedy", "-H", "H2"),
        ("-a", "icba", "-H", "H3", "--drop", "0.2"),
        ("-a", "cbba", "-H", "auto"),
        ("-a", "ai-cbba", "-H", "auto"),
        ("-a", "oracle", "--topology", "ring"),
    ],
)
def test_flags_the_algorithm_uses_are_accepted(scenario: Path, args: tuple[str, ...]) -> None:
    res = run("solve", str(scenario), "--json", *args)
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    if "-H" in args and args[args.index("-H") + 1] != "auto":
        assert doc["heuristic"] == args[args.index("-H") + 1]
    if "auto" in args:
        assert doc["algorithm"] == "ai-cbba"


def test_a_dash_reads_the_scenario_from_stdin(scenario: Path) -> None:
    """``solve -`` and ``scenario validate -`` read stdin; the result is the file's."""
    from_stdin = run("solve", "-", "--json", stdin=scenario.read_text())
    from_file = run("solve", str(scenario), "--json")
    assert from_stdin.exit_code == 0, from_stdin.stderr
    assert json.loads(from_stdin.stdout)["assignment"] == json.loads(from_file.stdout)["assignment"]
    val = run("scenario", "validate", "-", "--json", stdin=scenario.read_text())
    assert val.exit_code == 0 and json.loads(val.stdout)["valid"] is True
    bad = run("solve", "-", stdin="{")
    assert bad.exit_code == 2 and one_line(bad.stderr).startswith("error: <stdin>: scenario: invalid JSON")


def test_weights_flag_uses_the_given_weights(scenario: Path, tmp_path: Path) -> None:
    """``--weights`` loads another file (a copy of the shipped one gives the same choice); a file that
    is not weights exits 2 in one line without numpy's allow_pickle text."""
    import shutil

    copy = tmp_path / "mine.npz"
    shutil.copy(DEFAULT_WEIGHTS, copy)
    shipped = json.loads(run("solve", str(scenario), "-a", "ai-cbba", "--json").stdout)
    mine = run("solve", str(scenario), "-a", "ai-cbba", "--weights", str(copy), "--json")
    assert mine.exit_code == 0, mine.stderr
    assert json.loads(mine.stdout)["predictions"] == shipped["predictions"]
    bad = run("solve", str(scenario), "-a", "ai-cbba", "--weights", str(scenario))
    line = one_line(bad.stderr)
    assert bad.exit_code == 2 and line.startswith("error: --weights:") and "pickle" not in line


def test_the_selector_names_a_non_finite_prediction_instead_of_stopiteration() -> None:
    """A NaN or infinite prediction raises a ValueError that says so (it used to be StopIteration,
    whose empty message gave the swarm's "the learned selector failed on this mission ()")."""
    with pytest.raises(ValueError, match="H2.*not a finite number"):
        choose({"H1": 1.0, "H2": float("nan"), "H3": 2.0, "H4": 0.5})
    with pytest.raises(ValueError, match="H1, H3"):
        choose({"H1": float("inf"), "H2": 1.0, "H3": float("-inf"), "H4": 0.5})


@pytest.mark.parametrize(
    "field, value, named",
    [
        ("reward", 1e308, "tasks[0].reward"),
        ("position", [1e300, 0.0], "tasks[0].position[0]"),
    ],
)
def test_huge_numbers_are_refused_by_validate_and_solve(tmp_path: Path, field: str, value, named: str) -> None:
    """A reward of 1e308 or a position of 1e300 used to validate, then crash the selector or print
    ``nan`` scores; now validation refuses it naming the field."""
    doc = generate("uniform", 2, 3, 0).to_json()
    doc["tasks"][0][field] = value
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(doc))
    for args in (
        ("scenario", "validate", str(path)),
        ("solve", str(path), "-a", "ai-cbba"),
        ("solve", str(path), "-a", "exact"),
    ):
        res = run(*args)
        assert res.exit_code == 2, res.stdout
        assert one_line(res.stderr).startswith(f"error: {path}: {named}: must be at most")


def test_a_task_no_agent_can_do_is_named_in_one_warning(tmp_path: Path) -> None:
    """Legal, so exit 0, but ``validate`` and ``solve`` warn in one line naming the task, and the
    verdict carries the warning."""
    doc = generate("uniform", 2, 3, 0).to_json()
    doc["agents"][0]["capabilities"] = doc["agents"][1]["capabilities"] = ["survey"]
    doc["tasks"][2]["requires"] = "lift"
    path = tmp_path / "cap.json"
    path.write_text(json.dumps(doc))
    val = run("scenario", "validate", str(path), "--json")
    assert val.exit_code == 0
    assert "t2" in one_line(val.stderr) and "'lift'" in val.stderr and "t0" not in val.stderr
    assert json.loads(val.stdout)["warnings"] and "t2" in json.loads(val.stdout)["warnings"][0]
    solved = run("solve", str(path), "--json")
    assert solved.exit_code == 0 and "t2" in json.loads(solved.stdout)["verdict"]["warnings"][0]


def test_generate_refuses_an_impossible_size_in_one_line() -> None:
    """``--agents 99999999999`` used to reach numpy's 1.46 TiB memory error."""
    res = run("scenario", "generate", "--agents", "99999999999")
    assert res.exit_code == 2
    assert one_line(res.stderr).startswith("error: --agents: must be at most")
    res = run("scenario", "generate", "--tasks", "10000000000")
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --tasks: must be at most")


def test_generate_refuses_an_empty_name() -> None:
    """``--name ""`` used to write a scenario with an empty name."""
    for name in ("", "  "):
        res = run("scenario", "generate", "--name", name)
        assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --name:") and res.stdout == ""


def test_model_info_on_a_scenario_file_says_it_is_not_weights(scenario: Path) -> None:
    """``model info -w s.json`` used to talk about numpy's ``allow_pickle``."""
    res = run("model", "info", "-w", str(scenario))
    line = one_line(res.stderr)
    assert res.exit_code == 2 and line.startswith("error: --weights:") and "not a weights file" in line
    assert "pickle" not in line
