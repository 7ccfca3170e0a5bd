"""Agent daemons started by hand in tests (as on other hosts), and the processes of a swarm.

Shared by the Zenoh tests: :func:`start_agent` runs ``python -m aicbba_daemon.daemon.entry``
(without ``--exit-with-parent``, like an operator's daemon), :func:`stop_agents` ends exactly the
processes given (SIGCONT first, a stopped one could not act on SIGTERM, then SIGKILL after 10 s),
and :func:`processes_of` finds every live process whose command line names a swarm.
:func:`settled_kb` and :func:`growth_within` measure an agent's resident memory as growth over
its own baseline (docs/daemon.md, "Memory").
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def start_agent(
    aid: str, swarm: str, endpoint: str, *extra: str, mode: str = "client", stderr: Any = subprocess.DEVNULL
) -> subprocess.Popen:
    """One agent daemon ``aid`` of ``swarm``, connected to ``endpoint`` (multicast scouting off)."""
    cmd = [
        sys.executable,
        "-m",
        "aicbba_daemon.daemon.entry",
        "--id",
        aid,
        "--swarm",
        swarm,
        "-m",
        mode,
        "-e",
        endpoint,
        "--no-multicast-scouting",
        *extra,
    ]
    return subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=stderr)


def stop_agents(procs: list[subprocess.Popen]) -> None:
    """SIGCONT and SIGTERM each process still running, wait up to 10 s each, SIGKILL the rest."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGCONT)
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def processes_of(swarm: str) -> list[int]:
    """Pids of live processes whose command line names ``swarm``."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/stat") as f:
                zombie = f.read().rsplit(")", 1)[1].split()[0] == "Z"
        except OSError:
            continue
        if swarm in cmd and not zombie:
            out.append(int(pid))
    return out


def rss_kb(pid: int, field: str = "VmRSS") -> int:
    """``field`` of ``/proc/PID/status`` (kB)."""
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field))


def settled_kb(pids: list[int], window_s: float = 1.5) -> list[int]:
    """Each pid's smallest VmRSS over ``window_s`` (the agents give free heap back every second)."""
    low = [rss_kb(pid) for pid in pids]
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
        low = [min(k, rss_kb(pid)) for k, pid in zip(low, pids)]
    return low


def growth_within(pids: list[int], base: list[int], limit_kb: int, timeout_s: float = 6.0) -> list[int]:
    """Poll until every pid is within ``limit_kb`` of its ``base`` (or ``timeout_s``): the growths (kB)."""
    deadline = time.monotonic() + timeout_s
    while True:
        growth = [rss_kb(pid) - b for pid, b in zip(pids, base)]
        if max(growth) <= limit_kb or time.monotonic() > deadline:
            return growth
        time.sleep(0.05)
