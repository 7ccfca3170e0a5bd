"""Issue 17, item 4: results are never lost. ``--out`` on a full or read-only file system keeps
the result on stdout with one error line and exit 4 (not 1, "not converged"), or refuses before
anything runs; ``--out`` naming a device, a FIFO or a symbolic link writes through it, never
replacing it; SIGTERM and SIGHUP stop ``swarm run`` with a partial result like Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.verdict import EXIT_NOT_WRITTEN

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "s.json"
    path.write_text(generate("uniform", 3, 5, 0).dumps())
    return path


@pytest.fixture
def read_only(tmp_path: Path):
    """A tmpfs of our own mounted read-only (root only: the tests run as root here)."""
    if os.geteuid() != 0:
        pytest.fail("mounting a read-only tmpfs needs root")
    d = tmp_path / "ro"
    d.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=True)


@pytest.mark.parametrize("json_flag", [(), ("--json",)])
def test_a_full_device_keeps_the_result_on_stdout(scenario: Path, json_flag: tuple[str, ...]) -> None:
    """``-o /dev/full``: written through (ENOSPC), the result JSON on stdout, one error line, exit 4."""
    res = run("solve", str(scenario), "--algorithm", "cbba", "--out", "/dev/full", *json_flag)
    assert res.exit_code == EXIT_NOT_WRITTEN, res.output
    line = one_line(res.stderr)
    assert line.startswith("error: --out: cannot write /dev/full") and "stdout" in line
    doc = json.loads(res.stdout[res.stdout.index("{\n") :])
    assert doc["converged"] and doc["verdict"]["ok"]
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_a_read_only_file_system_is_refused_before_anything_runs(scenario: Path, read_only: Path) -> None:
    res = run("solve", str(scenario), "--algorithm", "cbba", "--out", str(read_only / "r.json"))
    assert res.exit_code == 2 and "read-only" in one_line(res.stderr) and res.stdout == ""


def test_a_symlink_is_written_through(scenario: Path, tmp_path: Path) -> None:
    target, link = tmp_path / "target.json", tmp_path / "link.json"
    target.write_text("old")
    link.symlink_to(target.name)
    res = run("solve", str(scenario), "--algorithm", "cbba", "--out", str(link))
    assert res.exit_code == 0, res.output
    assert link.is_symlink() and json.loads(target.read_text())["converged"]


def test_a_fifo_is_written_through_and_stays_a_fifo(scenario: Path, tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    res = run("solve", str(scenario), "--algorithm", "cbba", "--out", str(fifo))
    reader.join(30)
    assert res.exit_code == 0, res.output
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and json.loads(got[0])["converged"]


def test_dev_stdout_gets_the_result(scenario: Path) -> None:
    """``-o /dev/stdout`` from a shell: the result arrives on the pipe, /dev/stdout is untouched."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cli.main",
            "solve",
            str(scenario),
            "--algorithm",
            "cbba",
            "-o",
            "/dev/stdout",
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count('"verdict"') == 2  # once from -o, once from --json


@pytest.mark.zenoh
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_give_a_partial_result(sig: signal.Signals, code: int) -> None:
    """A mission that cannot agree soon (6 s latency) is stopped by the signal: the partial
    result is on stdout with ``interrupted: true``, ``interrupted_by`` the signal, and the reason
    says interrupted (not the timeout); the exit code is 128 + the signal."""
    import secrets

    name = f"sig-{secrets.token_hex(4)}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cli.main",
            "swarm",
            "run",
            "--agents",
            "3",
            "--tasks",
            "8",
            "--latency-ms",
            "6000",
            "--timeout",
            "60",
            "--swarm",
            name,
            "--json",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while len(_processes_of(name)) < 4 and time.monotonic() < deadline:  # the agents are up
            time.sleep(0.1)
        time.sleep(4.0)  # mid-mission (published; no agreement under 6 s latency yet)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == code, err
    doc = json.loads(out)
    assert doc["interrupted"] is True and doc["interrupted_by"] == sig.name
    assert doc["verdict"]["reasons"][-1] == f"interrupted by {sig.name}"
    assert not any("timeout" in r for r in doc["verdict"]["reasons"])


def _processes_of(swarm: str) -> list[int]:
    """Pids of live processes whose command line names ``swarm`` (the run and its agents)."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if swarm.encode() in f.read():
                    out.append(int(pid))
        except OSError:
            continue
    return out
