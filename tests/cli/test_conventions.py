"""Issue 11, conventions users look for: ``--version``/``-V``, shell completion, bare groups print
help without an empty ``error:``, flags show no ``<bool>`` metavar, ``--no-spawn`` reads as one
flag, unknown options suggest only near spellings, and the daemon commands' errors name the flag
(``agent --drop``), refuse ``router -m client`` and carry no Rust source paths."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

from aicbba_cli.main import full_command
from aicbba_cli.swarm_checks import agent_flag_error, without_source_paths

ROOT = Path(__file__).resolve().parents[2]


def every_command_path() -> list[list[str]]:
    paths: list[list[str]] = [[]]

    def walk(prefix: list[str], group) -> None:
        for name, cmd in group.commands.items():
            paths.append(prefix + [name])
            if hasattr(cmd, "commands"):
                walk(prefix + [name], cmd)

    walk([], full_command())
    return paths


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_version_prints_the_one_version_the_package_and_its_metadata_give(flag: str) -> None:
    """pyproject.toml reads ``aicbba_daemon.__version__`` (dynamic); the installed metadata agrees."""
    import aicbba_daemon

    res = run(flag)
    assert res.exit_code == 0 and res.stdout.strip() == f"aicbba {aicbba_daemon.__version__}"
    assert version("aicbba") == aicbba_daemon.__version__


def test_shell_completion_is_offered_and_completes() -> None:
    """``--install-completion`` / ``--show-completion`` exist, and the completion protocol answers."""
    res = run("--help")
    assert "--install-completion" in res.stdout and "--show-completion" in res.stdout
    script = run("--show-completion", "bash")
    assert script.exit_code == 0 and "_aicbba_completion" in script.stdout, (script.output, script.exception)
    env = {**os.environ, "_AICBBA_COMPLETE": "complete_bash", "COMP_WORDS": "aicbba sol", "COMP_CWORD": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60
    )
    assert proc.stdout.split() == ["solve"]


@pytest.mark.parametrize("args", [[], ["swarm"], ["scenario"], ["experiment"]])
def test_a_bare_group_prints_its_help_and_no_empty_error_line(args: list[str]) -> None:
    """``aicbba`` and ``aicbba swarm`` used to print the help, then ``error: `` with nothing after."""
    proc = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", *args], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert "Usage: aicbba" in proc.stdout + proc.stderr
    assert not re.search(r"^error:", proc.stdout + proc.stderr, re.M), proc.stderr


def test_no_help_shows_a_bool_metavar_or_a_double_negative() -> None:
    """Flags take no value, so no ``<bool>`` (``--json <bool>``, even ``--help <bool>``); and no
    ``--no-no-spawn`` / ``--no-once``."""
    for path in every_command_path():
        res = run(*path, "--help")
        assert res.exit_code == 0, path
        assert "<bool>" not in res.stdout, path
        assert "--no-no-" not in res.stdout and "--no-once" not in res.stdout, path
    assert "--no-spawn" in run("swarm", "run", "--help").stdout


def test_an_unknown_option_suggests_only_a_near_spelling() -> None:
    """``--bogus`` used to suggest "(Possible options: --out)"."""
    line = one_line(run("solve", "--bogus").stderr)
    assert line == "error: No such option: --bogus (see aicbba solve --help)"
    assert one_line(run("solve", "--jsn").stderr) == "error: No such option: --jsn (did you mean --json?)"


def test_agent_drop_names_the_flag_and_the_file_field_keeps_its_name(tmp_path: Path) -> None:
    """``agent --drop -1`` used to say only ``faults.drop``; a bad value from the settings file still
    names the TOML field."""
    res = run("agent", "--id", "a0", "--drop", "-1")
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --drop")
    toml = tmp_path / "agent.toml"
    toml.write_text('id = "a0"\n[faults]\ndrop = 3\n')
    res = run("agent", "--settings", str(toml))
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: faults.drop:")
    assert agent_flag_error(ValueError("faults.seed: bad"), {"seed": 3}) == "--seed (faults.seed): bad"
    assert agent_flag_error(ValueError("faults.seed: bad"), {"seed": None}) == "faults.seed: bad"


def test_router_in_client_mode_is_refused_in_one_line() -> None:
    """``router -m client`` used to wait, then exit 1 with a Rust source path."""
    res = run("router", "-m", "client")
    assert res.exit_code == 2
    assert one_line(res.stderr).startswith("error: --mode client:")


def test_zenoh_error_text_loses_its_rust_source_path() -> None:
    raw = (
        "connect: cannot open a zenoh session (tcp/0.0.0.0:7447): timeout at "
        "/root/.cargo/git/checkouts/zenoh-9c599d5ef3e0480e/cc83980/zenoh/src/net/runtime/orchestrator.rs:1253."
    )
    assert without_source_paths(raw) == "connect: cannot open a zenoh session (tcp/0.0.0.0:7447): timeout"
    assert without_source_paths("plain message") == "plain message"
