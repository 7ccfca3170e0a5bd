"""Issue 17, item 6: an honest run prints no warning. ``python tests/daemon/clean_runs.py
[--fresh 50] [--persistent 50]``.

*Fresh*: ``swarm run`` spawning its own agents, mixed sizes. *Persistent*: hand-started agent
daemons a0..a3 on one loopback router take mission after mission of mixed sizes (5 to 300 tasks,
a small one often right after a big one), each from a new ``swarm run --no-spawn`` (a new
orchestrator, as an operator would run them). Counts the runs whose result carries a
``verdict.warnings`` line or whose stderr has a ``warning:`` line, and the runs that did not exit
0; prints one line per kind and a JSON summary; exit 1 when any run warned or failed.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_agents import ROOT, start_agent, stop_agents  # noqa: E402

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.router import loopback_router  # noqa: E402

SIZES = [300, 5, 120, 8, 60, 200, 12, 40]


def swarm_run(args: list[str]) -> tuple[int, dict | None, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", "swarm", "run", *args, "--json", "--timeout", "60"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    try:
        doc = json.loads(proc.stdout)
    except ValueError:
        doc = None
    return proc.returncode, doc, proc.stderr


def judge(code: int, doc: dict | None, err: str) -> list[str]:
    out = []
    if code != 0:
        out.append(f"exit {code}")
    warned = (doc or {}).get("verdict", {}).get("warnings", []) + [ln for ln in err.splitlines() if "warning:" in ln]
    out += [f"warning {w}" for w in warned]
    return out


def fresh(n: int, tmp: Path) -> list[list[str]]:
    rows = []
    for r in range(n):
        m = SIZES[r % len(SIZES)] // 4 + 4
        code, doc, err = swarm_run(["--agents", "4", "--tasks", str(m), "--seed", str(r)])
        rows.append(judge(code, doc, err))
    return rows


def persistent(n: int, tmp: Path) -> list[list[str]]:
    router, ep = loopback_router()
    name = f"clean-{secrets.token_hex(3)}"
    procs = [start_agent(f"a{i}", name, ep) for i in range(4)]
    rows = []
    try:
        for r in range(n):
            f = tmp / f"s{r}.json"
            f.write_text(generate("uniform", 4, SIZES[r % len(SIZES)], seed=r).dumps())
            args = [str(f), "--no-spawn", "-e", ep, "--no-multicast-scouting", "--swarm", name]
            if r == 0:
                args += ["--startup-timeout", "60"]
            code, doc, err = swarm_run(args)
            rows.append(judge(code, doc, err))
    finally:
        stop_agents(procs)
        router.close()
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fresh", type=int, default=50)
    ap.add_argument("--persistent", type=int, default=50)
    args = ap.parse_args()
    summary = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind, n in (("persistent", args.persistent), ("fresh", args.fresh)):
            t0 = time.monotonic()
            rows = fresh(n, Path(tmp)) if kind == "fresh" else persistent(n, Path(tmp))
            bad = {i: p for i, p in enumerate(rows) if p}
            summary[kind] = {"runs": n, "bad": len(bad), "problems": bad, "wall_s": round(time.monotonic() - t0, 1)}
            print(f"{kind:10s} runs {n:3d}  with a warning or not exit 0: {len(bad):3d}", flush=True)
            for i, p in bad.items():
                print(f"    run {i}: {'; '.join(p)[:300]}", flush=True)
    print(json.dumps(summary))
    return 1 if any(s["bad"] for s in summary.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
