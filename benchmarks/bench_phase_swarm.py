"""The improvement phase on real swarms: score gain and time to agree, with and without it.

    python benchmarks/bench_phase_swarm.py                       # 10 x 50, 20 seeds, six families in turn
    python benchmarks/bench_phase_swarm.py --seeds 6 --check CHECKER.py --json

For each seed (70000, 70001, ...; the families uniform, clustered, depot, tight, loose, hetero in
turn) the script writes the scenario with ``aicbba scenario generate``, then runs ``aicbba swarm
run FILE --json -H H`` twice, interleaved: with the phase (the default) and ``--no-improve`` (plain
CBBA), one swarm at a time. Each result is checked by the run's own verdict (exit 0, conflict-free,
feasible) and, with ``--check PATH``, by an independent checker called as ``PATH SCENARIO RESULT``
(exit 0 when the result's assignment and figures hold). It prints one line per seed and the
medians: the score gain as a fraction of plain CBBA's, the time to agree
(``time_to_converge_s``: mission published -> last state change, the phase included) and the
time the orchestrator detected it (``time_to_detect_s``) with and without, their ratio, the
phase's rounds, messages, time and CPU (the agents' CPU time in their phases, summed).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

FAMILIES = ("uniform", "clustered", "depot", "tight", "loose", "hetero")


def _aicbba(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "aicbba_cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=os.environ.copy())


def run_one(
    scn: Path, out: Path, improve: bool, check: str | None, heuristic: str = "H1", keep: Path | None = None
) -> dict:
    """One ``swarm run`` of ``scn``: its result's figures, and whether every check passed."""
    flags = [] if improve else ["--no-improve"]
    proc = _aicbba("swarm", "run", str(scn), "--json", "-o", str(out), "--heuristic", heuristic, *flags)
    row: dict = {"exit": proc.returncode}
    if not out.exists():
        row.update(ok=False, error=proc.stderr.strip().splitlines()[-1:] or ["no result"])
        return row
    res = json.loads(out.read_text())
    m = res["metrics"]
    row.update(
        score=res["score"],
        conflicts=res["conflicts"],
        feasible=res["feasible"],
        converge_s=m["time_to_converge_s"],
        detect_s=m["time_to_detect_s"],
        messages=m["messages_sent"],
        improve=m.get("improve"),
    )
    ok = proc.returncode == 0 and res["conflicts"] == 0 and res["feasible"]
    if check is not None:
        judged = subprocess.run([sys.executable, check, str(scn), str(out)], capture_output=True, text=True)
        row["checked"] = judged.returncode == 0
        ok = ok and row["checked"]
    row["ok"] = ok
    if not ok and keep is not None:  # a failing run's scenario and result, to look at later
        keep.mkdir(parents=True, exist_ok=True)
        for f in (scn, out):
            (keep / f.name).write_bytes(f.read_bytes())
    return row


def _median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--tasks", type=int, default=50)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=70000)
    ap.add_argument("--heuristic", default="H1", help="the agents' bids (swarm run's default H1; auto = ai-cbba)")
    ap.add_argument("--check", help="an independent checker, called as CHECK SCENARIO RESULT")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON too")
    ap.add_argument("--keep", type=Path, help="copy the scenario and result of every failing run here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.seeds):
            seed, family = args.first_seed + k, FAMILIES[k % len(FAMILIES)]
            scn = Path(tmp) / f"{family}-{seed}.json"
            gen = _aicbba(
                "scenario", "generate", "-n", str(args.agents), "-m", str(args.tasks),
                "--seed", str(seed), "--family", family, "-o", str(scn),
            )  # fmt: skip
            if gen.returncode:
                sys.exit(f"scenario generate failed: {gen.stderr.strip()}")
            phase = run_one(scn, Path(tmp) / f"phase-{seed}.json", True, args.check, args.heuristic, args.keep)
            plain = run_one(scn, Path(tmp) / f"plain-{seed}.json", False, args.check, args.heuristic, args.keep)
            row = {"seed": seed, "family": family, "phase": phase, "plain": plain}
            if phase.get("score") is not None and plain.get("score"):
                row["gain"] = (phase["score"] - plain["score"]) / abs(plain["score"])
            rows.append(row)
            imp = phase.get("improve") or {}
            print(
                f"{family:9s} {seed}  plain {plain.get('score', float('nan')):8.2f} "
                f"phase {phase.get('score', float('nan')):8.2f}  gain {row.get('gain', float('nan')):+.3f}  "
                f"agree {plain.get('converge_s')} -> {phase.get('converge_s')} s  "
                f"detect {plain.get('detect_s')} -> {phase.get('detect_s')} s  rounds {imp.get('rounds')} "
                f"msgs {imp.get('messages_sent')} phase {imp.get('wall_s')} s cpu {imp.get('cpu_s')} s  "
                f"ok {plain.get('ok')}/{phase.get('ok')}",
                flush=True,
            )
    good = [r for r in rows if r["phase"].get("ok") and r["plain"].get("ok")]
    conv_p = [r["plain"]["converge_s"] for r in good]
    conv_i = [r["phase"]["converge_s"] for r in good]
    det_p = [r["plain"]["detect_s"] for r in good]
    det_i = [r["phase"]["detect_s"] for r in good]
    summary = {
        "runs": len(rows),
        "both_ok": len(good),
        "gain_median": _median([r["gain"] for r in good]),
        "gain_min": min((r["gain"] for r in good), default=None),
        "phase_not_lower": sum(r["phase"]["score"] >= r["plain"]["score"] - 1e-6 for r in good),
        "converge_s_median": [_median(conv_p), _median(conv_i)],
        "detect_s_median": [_median(det_p), _median(det_i)],
        "converge_ratio_median": _median([b / a for a, b in zip(conv_p, conv_i) if a]),
        "detect_ratio_median": _median([b / a for a, b in zip(det_p, det_i) if a]),
        "rounds_median": _median([r["phase"]["improve"]["rounds"] for r in good if "rounds" in r["phase"]["improve"]]),
        "phase_messages_median": _median(
            [r["phase"]["improve"]["messages_sent"] for r in good if "rounds" in r["phase"]["improve"]]
        ),
        "phase_wall_s_median": _median(
            [r["phase"]["improve"]["wall_s"] for r in good if "rounds" in r["phase"]["improve"]]
        ),
        "phase_cpu_s_median": _median(  # the agents' CPU in the phase, summed: over the cores, about its wall time
            [r["phase"]["improve"]["cpu_s"] for r in good if "cpu_s" in r["phase"]["improve"]]
        ),
        "checked": args.check is not None,
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
