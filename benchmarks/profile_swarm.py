"""Where the CPU goes in a swarm run: py-spy samples every process of one ``aicbba swarm run``.

    python benchmarks/profile_swarm.py                         # 50 x 200, uniform, seed 1
    python benchmarks/profile_swarm.py --size 10x50 --rate 50
    python benchmarks/profile_swarm.py --raw out/profile.txt --json

It writes the scenario of ``scenario generate --family FAMILY --agents N --tasks M --seed SEED``,
runs ``swarm run`` on it under ``py-spy record --subprocesses --gil --format raw`` (py-spy must
be on PATH and allowed to trace children: root, or ``ptrace_scope`` 0), and sums the samples of
the thread holding each process's GIL (the Python work; a thread waiting for the GIL or for a CPU
is not counted, nor are zenoh's own threads) by process role (agent, router, orchestrator) and, within the
agents, by what the innermost known frame was doing (:data:`KINDS`, first match from the leaf
up). Samples are CPU time at ``--rate`` per second: 100 samples at 25 Hz are 4 CPU-seconds.

The swarm run is driven through the ``aicbba`` entry point of whatever tree is first on
``PYTHONPATH``, so the same script profiles an older checkout (before) and this one (after).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

#: What an agent's sample was doing, by the first frame from the leaf up whose text matches.
KINDS: tuple[tuple[str, str], ...] = (
    ("heartbeat thread (beacon)", r"beacon\.py"),
    ("stamp bound (admission)", r"stamps\.py"),
    ("bundle building (SGA)", r"_sga|sga_numpy|build_bundle|bundle\.py|add_tasks|sga\.py"),
    ("consensus (decision table)", r"consensus|consensus_many|step_all"),
    ("engine step, other", r"cbba\.py"),
    ("encode / decode", r"wire\.py|wirebase|deltas\.py|msgpack|zlib|encode|decode"),
    ("session rules", r"session/|membership"),
    ("statuses and plans", r"status|plans\.py|report\.py"),
    ("inbox and delivery", r"inbox\.py|deliver"),
    ("zenoh put / callbacks", r"zenoh|transport/"),
    ("daemon loop, other", r"daemon/"),
    ("start-up (imports)", r"<module>|importlib|_bootstrap"),
)


def role(proc: str) -> str:
    """The role of a sampled process, from its command line as py-spy names it."""
    if "daemon.router" in proc:
        return "router"
    if "daemon.launcher" in proc or "daemon.entry" in proc:  # agents fork from the warm launcher
        return "agent"
    return "orchestrator"


def kind(frames: list[str]) -> str:
    for frame in reversed(frames):
        for name, pattern in KINDS:
            if re.search(pattern, frame):
                return name
    return "other (stdlib, numpy)"


def summarize(raw: Path) -> dict:
    """Samples by role, and the agents' samples by kind, of a py-spy raw (collapsed) file."""
    roles: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        frames = stack.split(";")
        procs = [f for f in frames if f.startswith("process ")]  # the process and its ancestors first
        r = role(procs[-1] if procs else "")
        roles[r] += int(count)
        if r == "agent":
            kinds[kind(frames[len(procs) :])] += int(count)
    total = sum(kinds.values()) or 1
    return {
        "samples_by_role": dict(roles.most_common()),
        "agent_samples_by_kind": {k: {"samples": v, "share": round(v / total, 3)} for k, v in kinds.most_common()},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="50x200")
    ap.add_argument("--family", default="uniform")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rate", type=int, default=25, help="py-spy samples per second per process")
    ap.add_argument("--heuristic", default="H1")
    ap.add_argument("--raw", type=Path, help="keep py-spy's raw file here")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    n, m = (int(x) for x in args.size.split("x"))
    entry = [sys.executable, "-c", "import sys; from aicbba_cli.main import main; sys.exit(main())"]
    with tempfile.TemporaryDirectory() as tmp:
        scn = Path(tmp) / "scn.json"
        raw = args.raw or Path(tmp) / "profile.txt"
        gen = ["scenario", "generate", "--family", args.family, "--agents", str(n), "--tasks", str(m)]
        subprocess.run([*entry, *gen, "--seed", str(args.seed), "--out", str(scn)], check=True, capture_output=True)
        out = Path(tmp) / "result.json"
        run = [*entry, "swarm", "run", str(scn), "-H", args.heuristic, "--json", "--startup-timeout", "120"]
        spy = ["py-spy", "record", "--subprocesses", "--gil", "--format", "raw", "--rate", str(args.rate)]
        spy += ["--output", str(raw)]
        err = Path(tmp) / "stderr.txt"
        with out.open("w") as fh, err.open("w") as fe:
            code = subprocess.run([*spy, "--", *run], stdout=fh, stderr=fe, env=os.environ).returncode
        text = out.read_text()  # py-spy's own banner comes first
        if "{" not in text:
            sys.exit(f"swarm run printed no result (exit {code}): {err.read_text()[-400:]}")
        result, _ = json.JSONDecoder().raw_decode(text[text.index("{") :])  # and its summary after
        summary = {
            "size": args.size,
            "family": args.family,
            "seed": args.seed,
            "rate_hz": args.rate,
            "exit_code": code,
            "time_to_converge_s": result.get("metrics", {}).get("time_to_converge_s"),
            "departures": result.get("metrics", {}).get("departures_seen"),
            **summarize(raw),
        }
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(
        f"{args.size} {args.family} seed {args.seed}: exit {code}, converged in {summary['time_to_converge_s']} s, "
        f"departures {summary['departures']}"
    )
    for r, v in summary["samples_by_role"].items():
        print(f"  {r:12} {v:7} samples ({v / args.rate:.1f} CPU-s)")
    for k, v in summary["agent_samples_by_kind"].items():
        print(f"    agent: {k:28} {v['share']:6.1%}  ({v['samples']} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
