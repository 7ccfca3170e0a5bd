"""Issues 22 and 17.5: what a new user trips on, refused up front in one line (exit 2) before
anything is generated, spawned or connected; one rule for ids in every command; one shape of
``--json``; an interrupted verdict that says so."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

import aicbba_cli.swarm_checks as checks
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import MAX_AGENTS, MAX_TASKS
from aicbba_daemon.core.verdict import EXIT_INTERRUPTED, exit_code, make_verdict
from aicbba_daemon.transport.wire import MAX_MISSION_AGENTS, MAX_MISSION_TASKS

ROOT = Path(__file__).resolve().parents[2]
#: Where no one listens: a --no-spawn run that got past the checks fails to connect (exit 1).
NOWHERE = "tcp/127.0.0.1:9"


def _scenario_file(tmp_path: Path, n_agents: int = 3, n_tasks: int = 4, **agent0: object) -> Path:
    doc = generate("uniform", 3, n_tasks, 0).to_json()
    doc["agents"] = [{**doc["agents"][i % 3], "id": f"a{i}"} for i in range(n_agents)]
    doc["agents"][0].update(agent0)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(doc))
    return path


# --- 22.3: no traceback for a missing torch or an impossible size ---


def test_train_without_torch_says_the_extra_before_generating_anything(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"  # torch hidden: importing it fails
        "from aicbba_cli.main import main\nsys.argv = ['aicbba', *sys.argv[1:]]\nmain()"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, "train", "-n", "3"],
        cwd=tmp_path,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr
    line = one_line(res.stderr)
    assert line.startswith("error: train: needs torch") and '".[train]"' in line
    assert not (tmp_path / "out").exists()  # no dataset was generated first


def test_sizes_over_the_caps_are_refused_by_the_generator_and_the_loader(tmp_path: Path) -> None:
    res = run("scenario", "generate", "-n", "100000", "-m", "100000")
    assert res.exit_code == 2 and one_line(res.stderr) == f"error: --agents: must be at most {MAX_AGENTS} (got 100000)"
    res = run("scenario", "generate", "-n", "4", "-m", str(MAX_TASKS + 1))
    assert res.exit_code == 2 and one_line(res.stderr).startswith(f"error: --tasks: must be at most {MAX_TASKS}")
    doc = generate("uniform", 1, 1, 0).to_json()
    doc["agents"] = [{**doc["agents"][0], "id": f"a{i}"} for i in range(MAX_AGENTS + 1)]
    path = tmp_path / "big.json"
    path.write_text(json.dumps(doc))
    for cmd in (("scenario", "validate"), ("solve",)):
        res = run(*cmd, str(path))
        assert res.exit_code == 2
        assert one_line(res.stderr) == (
            f"error: {path}: agents: {MAX_AGENTS + 1} agents: more than {MAX_AGENTS}, the most a scenario may hold"
        )


# --- 22.6: flags named as the user typed them, one rule, bad values shown ---


@pytest.mark.parametrize("heuristic", ["H1", "H2"])
def test_swarm_run_refuses_a_fixed_heuristic_with_ai_cbba_as_solve_does(heuristic: str) -> None:
    for cmd in ("solve", "swarm run --timeout 1"):
        res = run(*cmd.split(), "-a", "ai-cbba", "-H", heuristic)
        assert res.exit_code == 2, cmd
        assert one_line(res.stderr).startswith(f"error: -H/--heuristic {heuristic}: -a ai-cbba picks the heuristic")


@pytest.mark.parametrize(
    "args, line",
    [
        (("--latency-ms", "-5"), "error: --latency-ms: must be a finite number >= 0 (got -5.0)"),
        (("--timeout", "-1"), "error: --timeout: must be a finite number > 0 (got -1.0)"),
        (("--timeout", "0"), "error: --timeout: must be a finite number > 0 (got 0.0)"),
        (("--startup-timeout", "0"), "error: --startup-timeout: must be a finite number > 0 (got 0.0)"),
        (("--period-ms", "-3"), "error: --period-ms: must be a finite number > 0 (got -3.0)"),
    ],
)
def test_swarm_run_names_its_flags_not_internal_fields(args: tuple[str, ...], line: str) -> None:
    res = run("swarm", "run", *args)
    assert res.exit_code == 2 and one_line(res.stderr) == line


def test_a_bad_clock_skew_in_a_faults_file_shows_the_value(tmp_path: Path) -> None:
    faults = tmp_path / "f.toml"
    faults.write_text('[clock_skew]\na1 = "ten"\n')
    res = run("swarm", "run", "--faults", str(faults))
    assert res.exit_code == 2
    assert one_line(res.stderr) == "error: faults.clock_skew.a1: must be milliseconds within +-86400000 (got 'ten')"


@pytest.mark.parametrize(
    "toml, field",
    [('once = "yes"', "settings.once"), ("id = 3", "settings.id"), ("verbose = 1", "settings.verbose")],
)
def test_agent_settings_are_type_checked(tmp_path: Path, toml: str, field: str) -> None:
    settings = tmp_path / "a.toml"
    settings.write_text(f'swarm = "s"\n{toml}\n')
    res = run("agent", "--id", "a0", "--settings", str(settings), "-e", NOWHERE)
    assert res.exit_code == 2 and one_line(res.stderr).startswith(f"error: {field}: must be")


def test_a_directory_given_as_a_file_is_called_a_directory(tmp_path: Path) -> None:
    for args, flag in ((("train", "--data"), "--data"), (("model", "info", "--weights"), "--weights")):
        res = run(*args, str(tmp_path))
        assert res.exit_code == 2
        assert one_line(res.stderr).startswith(f"error: {flag}: {tmp_path} is a directory"), args


# --- 22.6 / 17.5: the same id rule in the validator, swarm run, the agent and deploy init ---

BAD_IDS = ["robot 1/α", "@a1", ".", "..", "a*", "$*", "a#", "a?", "a/b", "tab\there", "-x", "x" * 129]


@pytest.mark.parametrize("bad", BAD_IDS)
def test_agent_ids_zenoh_or_files_treat_specially_are_refused_everywhere(tmp_path: Path, bad: str) -> None:
    path = _scenario_file(tmp_path, id=bad)
    for cmd in (("scenario", "validate"), ("solve",), ("swarm", "run", "--timeout", "1")):
        res = run(*cmd, str(path))
        assert res.exit_code == 2, (cmd, res.stdout)
        line = one_line(res.stderr)
        assert line.startswith(f"error: {path}: agents[0].id: agent id ") and repr(bad) in line, cmd
    res = run(
        "deploy", "init", "--agents", f"a0,{bad}", "--endpoint", "tls/127.0.0.1:7447", "--out", str(tmp_path / "d")
    )
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --agents: ")
    assert not (tmp_path / "d").exists()
    res = run("agent", "--id", bad, "-e", NOWHERE)
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: id: ")


def test_plain_ids_still_pass(tmp_path: Path) -> None:
    path = _scenario_file(tmp_path, id="robot_1.a-b@x")
    assert run("scenario", "validate", str(path)).exit_code == 0


# --- 17.5: a mission over the agents' caps is refused before anything starts ---


def test_a_mission_over_the_agents_caps_is_refused_before_anything_starts(tmp_path: Path) -> None:
    n = MAX_MISSION_AGENTS + 1
    path = _scenario_file(tmp_path, n_agents=n)
    for extra in ((), ("--no-spawn", "-e", NOWHERE, "--startup-timeout", "1")):
        res = run("swarm", "run", str(path), "--timeout", "1", *extra)
        assert res.exit_code == 2
        assert one_line(res.stderr) == (
            f"error: {path}: {n} agents: more than {MAX_MISSION_AGENTS}, the most an agent daemon takes in one mission"
        )
    m = MAX_MISSION_TASKS + 1
    res = run("swarm", "run", "--agents", "2", "--tasks", str(m), "--no-spawn", "-e", NOWHERE, "--startup-timeout", "1")
    assert res.exit_code == 2
    assert one_line(res.stderr) == (
        f"error: --tasks: {m} tasks: more than {MAX_MISSION_TASKS}, the most an agent daemon takes in one mission"
    )


def test_a_swarm_too_big_for_the_machine_names_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(checks, "machine_capacity", lambda: 2)
    path = _scenario_file(tmp_path, n_agents=4)
    res = run("swarm", "run", str(path))
    assert res.exit_code == 2 and one_line(res.stderr).startswith(f"error: {path}: 4 agent processes need about")


# --- 22.8: one shape of --json for every experiment ---


def test_table2_json_has_the_shape_of_the_other_experiments(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aicbba_daemon.experiments import table2

    row: dict = {"agents": 2, "tasks": 6, "runs": 1, "converged": 1, **dict.fromkeys(table2.STATS, 0.1)}
    row["paper"] = dict(zip(table2.STATS, table2.PAPER_TABLE2[2]))
    monkeypatch.setattr(table2, "run_table2", lambda **kw: [row])
    res = run("experiment", "table2", "--out", str(tmp_path), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert set(doc) == {"files", "metrics"} and doc["metrics"]["rows"][0]["agents"] == 2
    assert str(tmp_path / "table2.csv") in doc["files"]


# --- 22.7: the verdict of an interrupted run matches its exit code and says so ---


@pytest.mark.parametrize("converged", [True, False])
def test_an_interrupted_verdict_says_interrupted_and_has_code_130(converged: bool) -> None:
    v = make_verdict(converged=converged, conflicts=0, feasible=True, interrupted="SIGINT")
    assert v["exit_code"] == EXIT_INTERRUPTED and not v["ok"] and v["reasons"][-1] == "interrupted by SIGINT"
    assert exit_code({"interrupted": True, "verdict": v}) == v["exit_code"]
    assert make_verdict(converged=True, conflicts=0, feasible=True)["exit_code"] == 0


# --- 22.9: solve's wall_s is the allocation's work, not a one-time import ---


def test_prim_wall_s_starts_after_scipys_import() -> None:
    """The clock starts after scipy's graph routines (about 0.3 s to import, once) are loaded, so
    ``solve -a prim`` reports the work; a fresh interpreter, since other tests import scipy."""
    code = (
        "import sys, time\n"
        "import aicbba_daemon.solve as s\n"
        "from aicbba_daemon.core.generate import generate\n"
        "seen = []\n"
        "real = time.perf_counter\n"
        "class Clock:\n"
        "    def perf_counter(self):\n"
        "        seen.append('scipy.sparse.csgraph' in sys.modules)\n"
        "        return real()\n"
        "s.time = Clock()\n"
        "s.solve(generate('uniform', 3, 9, 0), 'prim')\n"
        "print(seen[0])\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "True"


# --- 22.2 and 22.9: docs and hints that hold for a user with a checkout ---


def _repo_texts() -> list[Path]:
    files = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "deploy").rglob("*")]
    files += [*(ROOT / "aicbba_daemon").rglob("*.py"), *(ROOT / "cli").glob("*.py")]
    return [f for f in files if f.is_file() and f.suffix not in (".pyc", ".so", ".npz", ".png")]


def test_install_hints_work_from_a_checkout() -> None:
    """aicbba is not on a package index: ``pip install aicbba[deploy]`` would fail."""
    import re

    bad = re.compile(r"pip install\s+['\"]?aicbba\b")
    found = [f"{f.relative_to(ROOT)}: {m.group(0)}" for f in _repo_texts() for m in bad.finditer(f.read_text())]
    assert found == []


def test_formats_md_is_the_contract_the_code_cites() -> None:
    formats = (ROOT / "docs" / "formats.md").read_text()
    for needed in ("## Verdict and exit codes", "`interrupted`", "| 129, 130, 143 |", "| 3 |", "`exit_code`"):
        assert needed in formats, needed
    cites = [str(f.relative_to(ROOT)) for f in _repo_texts() if "CONTRACT" in f.read_text()]
    assert cites == []
