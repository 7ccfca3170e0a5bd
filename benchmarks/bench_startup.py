"""Whole-process start-up of the console script: what a user waits for before anything happens.

    python benchmarks/bench_startup.py            # 15 runs per command, medians and minimums
    python benchmarks/bench_startup.py --runs 5 --json

Each command runs as ``python -m aicbba_cli.main ...`` (what the ``aicbba`` script runs, without a
shim such as pyenv's in front). Reported: median and minimum wall time of the whole process, and
the modules that dominate the import of ``aicbba_cli.main`` (``-X importtime``, cumulative microseconds).
Also the CPU time (user + system) of each process, which a shared machine's load inflates less
than the wall time. On a shared machine the minimum is the better estimate of the cost itself.

The commands run with bytecode caching on (``PYTHONDONTWRITEBYTECODE`` removed from their
environment), as an installed package runs: the warm-up run of each command writes the ``.pyc``
files, and the timed runs read them instead of compiling the sources again.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The commands' environment: bytecode caching on (see the module docstring).
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
COMMANDS = {
    "aicbba --help": ["--help"],
    "aicbba solve (bundled 4x12)": ["solve"],
    "aicbba scenario validate (bundled)": [
        "scenario",
        "validate",
        str(ROOT / "aicbba_daemon" / "data" / "default.json"),
    ],
}


def wall(args: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one whole ``aicbba ARGS`` process, in seconds."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "aicbba_cli.main", *args],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _, _, usage = os.wait4(proc.pid, 0)
    proc.returncode = 0  # reaped here
    return time.perf_counter() - t0, usage.ru_utime + usage.ru_stime


def heaviest_imports(top: int = 8) -> list[tuple[str, int]]:
    """The top-level imports under ``aicbba_cli.main`` with the largest cumulative import time (us)."""
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import aicbba_cli.main"],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
    ).stderr
    rows = []
    for line in out.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, name = line.split("|")
        depth = (len(name) - len(name.lstrip())) // 2
        if depth <= 2 and cum.strip().isdigit():
            rows.append((name.strip(), int(cum)))
    return sorted(rows, key=lambda r: -r[1])[:top]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=15)
    p.add_argument("--json", action="store_true")
    ns = p.parse_args()
    report = {}
    for label, args in COMMANDS.items():
        wall(args)  # warm the OS caches
        runs = [wall(args) for _ in range(ns.runs)]
        times, cpu = [w for w, _ in runs], [c for _, c in runs]
        report[label] = {
            "median_s": round(statistics.median(times), 3),
            "min_s": round(min(times), 3),
            "cpu_median_s": round(statistics.median(cpu), 3),
            "cpu_min_s": round(min(cpu), 3),
        }
    report["imports_us"] = dict(heaviest_imports())
    if ns.json:
        print(json.dumps(report, indent=2))
        return
    for label, row in report.items():
        if label != "imports_us":
            print(
                f"{label:40s} median {row['median_s']:.3f} s  min {row['min_s']:.3f} s"
                f"  cpu median {row['cpu_median_s']:.3f} s  min {row['cpu_min_s']:.3f} s"
            )
    print("heaviest imports under aicbba_cli.main (cumulative):")
    for name, us in report["imports_us"].items():
        print(f"  {name:40s} {us / 1000:7.1f} ms")


if __name__ == "__main__":
    main()
