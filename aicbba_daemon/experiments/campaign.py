"""A fault campaign: every fault class on real swarms, each result checked independently.

For each seed (``seed``, ``seed + 1``, ...) and each class, one fresh swarm (its own name, its own
router and agent processes) allocates the uniform scenario of that seed under the class's faults;
the result is then judged by :mod:`.campaign_check` (recomputed from the scenario, never from the
project's scoring or verdict code) and against the verdict the class must give. The victims and
the partition groups are drawn from the seed, so a run can be repeated.

========================  =====================================================  ===========
class                     faults (seconds after the mission)                     expected
========================  =====================================================  ===========
``drop``                  drop 0.5, latency 30 +- 15 ms                          exit 0
``kill``                  SIGKILL one agent at 0.1-0.5 s                          0, departed
``kill-restart``          the same, restarted 1 s later                          exit 0
``hang-resume``           SIGSTOP one agent at 0.3 s, SIGCONT at 2.3 s           exit 0
``partition-heal``        two random halves at 0.5 s, healed at 2.5 s            exit 0
``clock-skew``            one agent +10 min, one -10 min; the lagging one        exit 0
                          killed at 0.1-0.5 s and restarted 1 s later
``hang``                  SIGSTOP one agent at 0.3 s, never resumed              3, silent
``partition``             two random halves at 0.5 s, never healed               3, components
``insider``               one agent's daemon forges another's stamp (or every    0, named
                          other's) at or just under 2**53 in its first 5 bids
``relay-router``          a third of the agents reach the rest only through a    0, departed
                          relay router process, SIGKILLed at 0.1-0.5 s
``relay-return``          the same relay, SIGKILLed once the swarm agreed and    exit 0, all
                          two robots execute a task, started again 3 s later     back, after
``hang-lease``            once agreed and two robots execute, SIGSTOP one        exit 0, all
                          agent for 12 s (past zenoh's 10 s lease), SIGCONT      back, after
========================  =====================================================  ===========

``insider`` and the relays are set up by :mod:`.rigs`: the insider is the real daemon run by
:mod:`.insider`; the relay is a router process of its own. Agents behind a dead relay are cut
off: their tokens vanish with the relay's session, so the swarm (and the verdict) counts them
departed, and they must hold nothing. The last two classes (:mod:`.zombies`) bring them back
after the result without them was published: they return as new incarnations, the
orchestrator lingers and publishes the next revision, and the live state read 2 s after the
run must equal that revision, with the task of the robot that stayed live never moved
("after" in the table).
"""

from __future__ import annotations

import csv
import json
import os
import secrets
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.generate import generate
from ..daemon.config import SwarmOptions
from ..daemon.faultplan import ClockSkew, FaultPlan, Partition, ProcessEvent
from ..daemon.orchestrator import Swarm
from ..files.atomic import atomic_path, write_text
from .campaign_check import Expected, check_result, check_verdict
from .plot import pyplot, save_png
from .rigs import Rig, check_rig, rigged
from .zombies import LINGER_S, Zombies

CLASSES = (
    "drop",
    "kill",
    "kill-restart",
    "hang-resume",
    "partition-heal",
    "clock-skew",
    "hang",
    "partition",
    "insider",
    "relay-router",
    "relay-return",
    "hang-lease",
)
#: The insider's forgeries (the ramp is left to tests/deploy: it may outlast a fast convergence).
INSIDER_VARIANTS = ("one_max", "all_max", "one_under_max", "all_under_max")
INSIDER_BIDS = 5
TEN_MINUTES_MS = 600_000.0
#: The classes whose agents come back after a result (:mod:`.zombies`).
ZOMBIE_CLASSES = ("relay-return", "hang-lease")
CSV_FIELDS = (
    "class",
    "seed",
    "exit_code",
    "expected",
    "verdict_ok",
    "verdict_right",
    "reasons",
    "warnings",
    "check_passed",
    "problems",
    "time_to_converge_s",
    "wall_s",
    "revisions",
    "swarm",
)


def plan(cls: str, agent_ids: Sequence[str], seed: int) -> tuple[dict[str, Any], Expected, Rig]:
    """The swarm options (keyword arguments of :class:`SwarmOptions`), the expected outcome and
    the rig (:mod:`.rigs`) of class ``cls`` for ``seed``; raises ValueError for an unknown class
    or too few agents."""
    if cls not in CLASSES:
        raise ValueError(f"classes: unknown class '{cls}' (known: {', '.join(CLASSES)})")
    ids = tuple(agent_ids)
    if len(ids) < 2:
        raise ValueError("agents: the fault classes need at least 2 agents")
    rng = np.random.default_rng([CLASSES.index(cls), seed])  # one generator per run, from the class and seed
    victim, other = (str(a) for a in rng.choice(ids, 2, replace=False))
    at = round(float(rng.uniform(0.1, 0.5)), 3)
    if cls in ZOMBIE_CLASSES:
        return _zombie(cls, ids, rng, victim)
    if cls in ("insider", "relay-router"):
        return _rigged(cls, ids, rng, victim, other, at)
    kwargs, expected = _plain(cls, ids, rng, victim, other, at)
    return kwargs, expected, Rig()


def _rigged(
    cls: str, ids: tuple[str, ...], rng: np.random.Generator, victim: str, other: str, at: float
) -> tuple[dict[str, Any], Expected, Rig]:
    if cls == "insider":  # ``victim`` forges; ``other`` is the first of its victims
        variant = str(rng.choice(INSIDER_VARIANTS))
        victims = [ids.index(other)] + [i for i, a in enumerate(ids) if a not in (victim, other)]
        forgery = (variant, str(INSIDER_BIDS), ",".join(map(str, victims)))
        return {}, Expected(0, live=ids, named=(victim,)), Rig(insider=victim, forgery=forgery)
    behind = tuple(sorted(str(a) for a in rng.choice(ids, max(1, len(ids) // 3), replace=False)))
    rest = tuple(a for a in ids if a not in behind)
    expected = Expected(0, live=rest, gone=behind, departed=behind)
    return {}, expected, Rig(relay=behind, relay_kill_at=at)


def _zombie(
    cls: str, ids: tuple[str, ...], rng: np.random.Generator, victim: str
) -> tuple[dict[str, Any], Expected, Rig]:
    linger = {"linger_s": LINGER_S[cls]}
    if cls == "relay-return":
        behind = tuple(sorted(str(a) for a in rng.choice(ids, max(1, len(ids) // 3), replace=False)))
        return linger, Expected(0, live=ids), Rig(relay=behind, zombie=cls)
    return linger, Expected(0, live=ids), Rig(zombie=cls, hung=victim)


def _plain(
    cls: str, ids: tuple[str, ...], rng: np.random.Generator, victim: str, other: str, at: float
) -> tuple[dict[str, Any], Expected]:
    everyone = Expected(0, live=ids)
    rest = tuple(a for a in ids if a != victim)
    shuffled = [str(a) for a in rng.permutation(ids)]
    half = len(ids) // 2
    groups = (tuple(sorted(shuffled[:half])), tuple(sorted(shuffled[half:])))
    if cls == "drop":
        return {"drop": 0.5, "latency_ms": 30.0, "jitter_ms": 15.0}, everyone
    if cls == "kill":
        return _faults(ProcessEvent(at, "kill", victim)), Expected(0, live=rest, gone=(victim,), departed=(victim,))
    if cls == "kill-restart":
        return _faults(ProcessEvent(at, "kill", victim), ProcessEvent(at + 1.0, "restart", victim)), everyone
    if cls == "hang-resume":
        return _faults(ProcessEvent(0.3, "hang", victim), ProcessEvent(2.3, "resume", victim)), everyone
    if cls == "hang":
        return _faults(ProcessEvent(0.3, "hang", victim)), Expected(3, live=rest, gone=(victim,), silent=(victim,))
    if cls == "clock-skew":  # ``other`` leads by 10 min, ``victim`` lags by 10 min and restarts
        skews = (ClockSkew(other, TEN_MINUTES_MS), ClockSkew(victim, -TEN_MINUTES_MS))
        restart = (ProcessEvent(at, "kill", victim), ProcessEvent(at + 1.0, "restart", victim))
        return {"faults": FaultPlan(process=restart, clock_skew=skews)}, everyone
    if cls == "partition-heal":
        return {"faults": FaultPlan(partitions=(Partition(groups, 0.5),), heals=(2.5,))}, everyone
    return {"faults": FaultPlan(partitions=(Partition(groups, 0.5),))}, Expected(3, live=ids, components=groups)


def _faults(*process: ProcessEvent) -> dict[str, Any]:
    """SwarmOptions keywords of a plan of process events alone."""
    return {"faults": FaultPlan(process=process)}


def leftovers(swarm: str) -> list[int]:
    """Pids of live (not zombie) processes whose command line names ``swarm`` (Linux /proc)."""
    out: list[int] = []
    if not os.path.isdir("/proc"):
        return out
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/stat") as f:
                zombie = f.read().rsplit(")", 1)[1].split()[0] == "Z"
        except (OSError, IndexError):
            continue
        if swarm in cmd.split() and not zombie:
            out.append(int(pid))
    return out


def run_one(cls: str, *, agents: int, tasks: int, seed: int, timeout_s: float = 40.0) -> dict[str, Any]:
    """One run of class ``cls``: a fresh swarm, the result, and both checks, as one row (the full
    result under ``"result"``, None when the swarm could not start)."""
    scn = generate("uniform", agents, tasks, seed)
    kwargs, expected, rig = plan(cls, scn.agent_ids, seed)
    name = f"faults-{cls}-{seed}-{secrets.token_hex(3)}"
    opts = SwarmOptions(swarm=name, seed=seed, timeout_s=timeout_s, startup_timeout_s=60.0, progress=False, **kwargs)
    t0 = time.monotonic()
    result: dict[str, Any] | None = None
    code: int | None = None
    try:
        with rigged(rig, opts, opts.timing(scn.n_agents)[1] / 1000.0) as r:
            with Swarm(scn.agent_ids, r.opts, via=r.via, wrap=r.wrap) as swarm:
                zombies = (
                    Zombies(rig.zombie, swarm, scn, rig.relay or (rig.hung or "",), r.relay) if rig.zombie else None
                )
                try:
                    result, code = swarm.run(scn, r.opts, zombies or r.on_tick)
                    rig_problems = check_rig(rig, swarm.procs, result)
                    rig_problems += zombies.check_after(result) if zombies is not None else []
                finally:
                    if zombies is not None:
                        zombies.close()
        verdict_problems = check_verdict(result, code, expected)
        check_problems = check_result(scn.to_json(), result, expected) + rig_problems
    except (TimeoutError, RuntimeError, ConnectionError, OSError) as exc:
        verdict_problems, check_problems = [f"run failed: {exc}"], [f"run failed: {exc}"]
    except KeyboardInterrupt:  # Ctrl-C while the swarm started: the campaign stops after this row
        code, verdict_problems, check_problems = 130, ["interrupted"], ["interrupted"]
    wall = time.monotonic() - t0
    left = leftovers(name)
    if left:
        check_problems.append(f"{len(left)} processes of the swarm left running")
    verdict = (result or {}).get("verdict", {})
    metrics = (result or {}).get("metrics", {})
    return {
        "class": cls,
        "seed": seed,
        "exit_code": code,
        "expected": expected.exit_code,
        "verdict_ok": verdict.get("ok"),
        "verdict_right": not verdict_problems,
        "reasons": "; ".join(verdict.get("reasons", [])),
        "warnings": "; ".join(verdict.get("warnings", [])),
        "check_passed": not check_problems,
        "problems": "; ".join(verdict_problems + check_problems),
        "time_to_converge_s": metrics.get("time_to_converge_s"),
        "wall_s": round(wall, 3),
        "revisions": " ".join(str(r.get("exit_code")) for r in metrics.get("revisions", [])),
        "swarm": name,
        "events": metrics.get("events", []),
        "result": result,
    }


def run_campaign(
    *,
    classes: Sequence[str] = CLASSES,
    runs: int = 20,
    agents: int = 10,
    tasks: int = 50,
    seed: int = 0,
    timeout_s: float = 40.0,
    on_row: Callable[[dict[str, Any], int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``runs`` seeds x ``classes``, interleaved (seed by seed) so a stopped campaign covers every
    class; ``on_row(row, done, total)`` after each run. Stops early when a run is interrupted."""
    for cls in classes:
        plan(cls, [f"a{i}" for i in range(agents)], seed)  # unknown classes fail before any swarm starts
    rows: list[dict[str, Any]] = []
    total = runs * len(classes)
    for s in range(seed, seed + runs):
        for cls in classes:
            row = run_one(cls, agents=agents, tasks=tasks, seed=s, timeout_s=timeout_s)
            rows.append(row)
            if on_row is not None:
                on_row(row, len(rows), total)
            if row["exit_code"] == 130:
                return rows
    return rows


def _p(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 4) if values else None


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per class: runs, verdicts right, checks passed, exit codes, time to converge median and p90."""
    out: dict[str, dict[str, Any]] = {}
    for cls in dict.fromkeys(r["class"] for r in rows):
        mine = [r for r in rows if r["class"] == cls]
        ttc = [r["time_to_converge_s"] for r in mine if r["time_to_converge_s"] is not None]
        out[cls] = {
            "runs": len(mine),
            "verdict_right": sum(r["verdict_right"] for r in mine),
            "checks_passed": sum(r["check_passed"] for r in mine),
            "expected": mine[0]["expected"],
            "exit_codes": {
                str(k): n
                for k, n in sorted(
                    Counter(r["exit_code"] for r in mine).items(), key=lambda kv: (kv[0] is None, kv[0] or 0)
                )
            },
            "ttc_median_s": _p(ttc, 50),
            "ttc_p90_s": _p(ttc, 90),
            "wall_median_s": _p([r["wall_s"] for r in mine], 50),
        }
    return out


def all_right(rows: Sequence[dict[str, Any]]) -> bool:
    """Whether every verdict was right and every check passed."""
    return all(r["verdict_right"] and r["check_passed"] for r in rows)


def write_outputs(rows: list[dict[str, Any]], out_dir: Path, config: dict[str, Any]) -> list[Path]:
    """``faults.csv``, ``faults.json``, (with matplotlib) ``faults.png``, and the full result of
    every run that went wrong under ``runs/CLASS-sSEED.json``; each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out_dir / "faults.csv", out_dir / "faults.json"
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    plain = [{k: v for k, v in r.items() if k != "result"} for r in rows]
    doc = {"config": config, "all_right": all_right(rows), "summary": summarize(rows), "rows": plain}
    write_text(json_path, json.dumps(doc, indent=2) + "\n")
    files = [csv_path, json_path]
    for r in rows:
        if not (r["verdict_right"] and r["check_passed"]) and r.get("result") is not None:
            (out_dir / "runs").mkdir(exist_ok=True)
            path = out_dir / "runs" / f"{r['class']}-s{r['seed']}.json"
            write_text(path, json.dumps(r["result"], indent=2, default=str) + "\n")
    png = _plot(rows, out_dir / "faults.png")
    return files + ([png] if png else [])


def _plot(rows: list[dict[str, Any]], path: Path) -> Path | None:
    plt = pyplot()
    if plt is None:
        return None
    classes = list(dict.fromkeys(r["class"] for r in rows))
    kinds = (
        ("right, checked", "tab:green", lambda r: r["verdict_right"] and r["check_passed"]),
        ("verdict wrong", "tab:red", lambda r: not r["verdict_right"] and r["result"] is not None),
        ("check failed", "tab:orange", lambda r: r["verdict_right"] and not r["check_passed"]),
        ("no result", "tab:gray", lambda r: r["result"] is None),
    )
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(classes))
    bottom = np.zeros(len(classes))
    for label, color, pick in kinds:
        counts = np.array([sum(1 for r in rows if r["class"] == c and pick(r)) for c in classes])
        ax1.bar(x, counts, bottom=bottom, color=color, label=label)
        bottom += counts
    ax1.set_xticks(x, classes, rotation=30, ha="right")
    ax1.yaxis.get_major_locator().set_params(integer=True)
    ax1.set_ylabel("runs")
    ax1.set_title("outcome per fault class")
    ax1.legend(fontsize=8)
    data = [
        [r["time_to_converge_s"] for r in rows if r["class"] == c and r["time_to_converge_s"] is not None]
        for c in classes
    ]
    ax2.boxplot([d or [np.nan] for d in data])
    ax2.set_xticks(x + 1, classes, rotation=30, ha="right")
    ax2.set_ylabel("time to converge (s)")
    ax2.set_title("time to converge per fault class")
    fig.tight_layout()
    return save_png(fig, path, dpi=120)
