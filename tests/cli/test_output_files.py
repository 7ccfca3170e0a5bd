"""Issue 11, files: every output goes through a temporary file and a rename, honours the umask,
is never half-written (Ctrl-C included), a killed run's temporaries are cleaned by the next run,
and a directory (or a file) where the other is expected is one line and exit 2, not a traceback."""

from __future__ import annotations

import gzip
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate
from aicbba_daemon.files.atomic import TMP_PREFIX, _host_tag, atomic_path, clean_stale
from aicbba_daemon.learned.dataset import read_dataset, write_dataset
from aicbba_daemon.learned.gcn import DEFAULT_WEIGHTS, load_weights, save_weights


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "s.json"
    path.write_text(generate("uniform", 3, 5, 0).dumps())
    return path


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(TMP_PREFIX)]


@pytest.mark.parametrize(
    "args",
    [
        ("solve", "{s}", "--out", "{d}"),
        ("solve", "{s}", "-o", "{d}"),
        ("scenario", "generate", "-o", "{d}"),
        ("dataset", "generate", "-n", "2", "-j", "1", "-o", "{d}"),
    ],
)
def test_a_directory_where_a_file_is_expected_is_one_line(tmp_path: Path, scenario: Path, args) -> None:
    """It used to be IsADirectoryError; now exit 2 naming the option, and nothing is written."""
    d = tmp_path / "folder"
    d.mkdir()
    res = run(*(a.format(s=scenario, d=d) for a in args))
    assert res.exit_code == 2
    line = one_line(res.stderr)
    assert line.startswith("error: --o") and "is a directory" in line
    assert list(d.iterdir()) == [] and temporaries(tmp_path) == []


def test_experiment_out_on_an_existing_file_is_one_line(tmp_path: Path) -> None:
    """``experiment fig3 --out existing_file.json`` used to be FileExistsError."""
    f = tmp_path / "existing_file.json"
    f.write_text("{}")
    res = run("experiment", "fig3", "--out", str(f), "-n", "2")
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --out:") and f.read_text() == "{}"


def test_train_refuses_a_scenario_as_data_and_a_non_npz_out(tmp_path: Path, scenario: Path) -> None:
    """``train -d scenario.json`` used to be gzip.BadGzipFile; ``train -o g0.txt`` wrote g0.txt.npz
    while saying g0.txt. Both now stop before any training with one line naming the option."""
    res = run("train", "-d", str(scenario), "-o", str(tmp_path / "w.npz"))
    assert res.exit_code == 2
    line = one_line(res.stderr)
    assert line.startswith("error: --data:") and "not a gzip JSON-lines dataset" in line
    res = run("train", "-d", str(scenario), "-o", str(tmp_path / "g0.txt"))
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --out: must end in .npz")
    res = run("train", "--install", "-o", str(tmp_path / "w.npz"))
    assert res.exit_code == 2 and "--install" in one_line(res.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_save_weights_writes_exactly_the_named_file(tmp_path: Path) -> None:
    """No ``.npz`` appended behind the caller's back: the named file and its sidecar, loadable."""
    w = load_weights(DEFAULT_WEIGHTS)
    save_weights(tmp_path / "g0.npz", w.arrays, {"note": "copy"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g0.json", "g0.npz"]
    back = load_weights(tmp_path / "g0.npz")
    assert back.meta["note"] == "copy"
    assert all(np.allclose(back[k], w[k], atol=1e-6) for k in w.arrays)


def test_an_interrupted_dataset_leaves_no_file_and_a_partial_one_is_refused(tmp_path: Path) -> None:
    """KeyboardInterrupt in the middle of the records leaves neither the dataset nor a temporary;
    a file with fewer records than its header's count (an old partial file) is refused on read."""

    def records():
        yield {"scenario": generate("uniform", 2, 2, 0).to_json(), "scores": [1, 2, 3, 4]}
        raise KeyboardInterrupt

    target = tmp_path / "d.jsonl.gz"
    with pytest.raises(KeyboardInterrupt):
        write_dataset(target, records(), {"seed": 0, "count": 5})
    assert list(tmp_path.iterdir()) == []
    with gzip.open(target, "wt") as fh:  # what the old code left behind on Ctrl-C
        fh.write(json.dumps({"kind": "aicbba-dataset", "version": 1, "count": 5}) + "\n")
        fh.write(json.dumps({"scenario": generate("uniform", 2, 2, 0).to_json(), "scores": [1, 2, 3, 4]}) + "\n")
    with pytest.raises(ValueError, match="holds 1 records but its header says 5"):
        read_dataset(target)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_during_dataset_generate_removes_the_temporary(tmp_path: Path, workers: str) -> None:
    """A real SIGINT to ``aicbba dataset generate`` while it writes (inline and with a worker pool):
    exit 130 with one line and no traceback, no dataset, no temporary left in the folder."""
    target = tmp_path / "d.jsonl.gz"
    # Ctrl-C handled even when this test runs with SIGINT ignored (a background job inherits that)
    boot = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from aicbba_cli.main import main; main()"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", boot, "dataset", "generate", "-n", "5000", "-j", workers, "--json", "-o", str(target)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        deadline = time.monotonic() + 60
        # records flowing into the temporary (so the workers are up: a worker still being born
        # when its pool is torn down prints the standard library's own traceback)
        while (
            time.monotonic() < deadline
            and proc.poll() is None
            and not any(p.stat().st_size > 0 for p in temporaries(tmp_path))
        ):
            time.sleep(0.05)
        assert temporaries(tmp_path), "the temporary never appeared"
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    assert list(tmp_path.iterdir()) == []


def test_a_killed_runs_temporaries_are_cleaned_by_the_next_run(tmp_path: Path, scenario: Path) -> None:
    """A temporary whose process is gone (SIGKILL) is removed by the next write into that folder;
    one of a live process (another run still writing), one from another machine sharing the folder
    and unrelated dotfiles stay."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = _host_tag()
    stale = tmp_path / f"{TMP_PREFIX}{dead.pid}-{host}-abc-r.json"
    stale.write_bytes(b"x" * 1000)
    live = tmp_path / f"{TMP_PREFIX}1-{host}-abc-r.json"  # pid 1 is always alive
    live.write_text("x")
    elsewhere = tmp_path / f"{TMP_PREFIX}{dead.pid}-00000000-abc-r.json"  # another machine's pid space
    elsewhere.write_text("x")
    other = tmp_path / ".hidden"
    other.write_text("x")
    res = run("solve", str(scenario), "-o", str(tmp_path / "r.json"))
    assert res.exit_code == 0, res.stderr
    assert not stale.exists() and (tmp_path / "r.json").is_file()
    assert live.exists() and elsewhere.exists() and other.exists()
    assert clean_stale(tmp_path) == []


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_honour_the_umask(tmp_path: Path, scenario: Path, mask: int, mode: int) -> None:
    """Results and scenarios used to be 0600 under umask 022 (mkstemp's mode); now 0666 & ~umask,
    as the dataset and PNG files always were."""
    old = os.umask(mask)
    try:
        assert run("solve", str(scenario), "-o", str(tmp_path / "r.json")).exit_code == 0
        assert run("scenario", "generate", "-o", str(tmp_path / "g.json")).exit_code == 0
        with atomic_path(tmp_path / "x.bin") as tmp:
            tmp.write_bytes(b"1")
    finally:
        os.umask(old)
    for name in ("r.json", "g.json", "x.bin"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode, name


def test_validate_json_reports_an_invalid_file_on_stdout(tmp_path: Path) -> None:
    """``scenario validate --json`` used to print nothing on stdout for an invalid file."""
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"version": 1, "agents": [{"id": "a0", "start": [0, 0], "enrgy": 3}], "tasks": []}))
    res = run("scenario", "validate", str(bad), "--json")
    assert res.exit_code == 2
    doc = json.loads(res.stdout)
    assert doc["valid"] is False and doc["field"] == "agents[0].enrgy" and "did you mean 'energy'" in doc["error"]
    assert one_line(res.stderr).startswith(f"error: {bad}: agents[0].enrgy:")


def test_a_real_sigkill_leftover_is_cleaned_by_the_next_run(tmp_path: Path, scenario: Path) -> None:
    """A process killed with SIGKILL inside ``atomic_path`` leaves its temporary; the next ``solve -o``
    into that folder removes it."""
    code = (
        "import sys, time; from aicbba_daemon.files.atomic import atomic_path\n"
        "with atomic_path(sys.argv[1]) as t:\n    t.write_bytes(b'x' * 100000); print('ready', flush=True)\n"
        "    time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / "big.json")],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        proc.kill()
        proc.wait(timeout=30)
    (left,) = temporaries(tmp_path)
    assert left.stat().st_size == 100000 and not (tmp_path / "big.json").exists()
    assert run("solve", str(scenario), "-o", str(tmp_path / "r.json")).exit_code == 0
    assert temporaries(tmp_path) == []


def test_sigterm_inside_atomic_path_removes_the_temporary(tmp_path: Path) -> None:
    """SIGTERM (the default of ``kill``) unwinds a write in progress: exit 143, nothing left."""
    code = (
        "import sys, time; from aicbba_daemon.files.atomic import atomic_path\n"
        "with atomic_path(sys.argv[1]) as t:\n    t.write_bytes(b'x'); print('ready', flush=True)\n"
        "    time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / "r.json")],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert len(temporaries(tmp_path)) == 1
        proc.terminate()
        assert proc.wait(timeout=30) == 143
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert list(tmp_path.iterdir()) == []
