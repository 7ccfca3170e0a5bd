"""A live campaign: event schedules on real swarms under each fault class, each run checked by
:mod:`.live_check` (docs/live.md's rules, independently of the project's judging).

Each run is a fresh swarm of the uniform scenario of its seed. Once it agreed, its robots drive
their plans (``--drive``, :data:`SPEED` units a second) while the schedule runs (seconds after the
first agreed result): at 0.3 s two tasks are added, at 0.8 s the second is cancelled, at 1.2 s the
class's own event, at 2.0 s a third task is added; then the robots drive until they are idle.

=============  ================================================================
class          its fault
=============  ================================================================
``drop``       every bid dropped with probability 0.3 on each link
``latency``    50 ms latency, +- 20 ms jitter, on every message
``kill``       one agent SIGKILLed at 1.2 s (it never comes back)
``restart``    one agent SIGKILLed at 1.2 s and started again at 2.4 s
``join``       a newcomer (its robot's description) joins at 1.2 s
``leave``      one agent stops (SIGTERM) at 1.2 s
``partition``  two random halves at 0.6 s (the cancel and the third add happen
               on the sides apart, robots drive on each), healed at 2.6 s
=============  ================================================================

Positions, rewards and victims are drawn from the seed. A run passes when the live run agreed
after every event and :func:`.live_check.check_live` finds no violation in its trace: no task in
two plans, no retired task back, every task done once, no executing task moved while its
agent was live, every final plan feasible from its robot's report.
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..core.generate import generate
from ..daemon.config import SwarmOptions
from ..daemon.live_events import LiveEvent
from ..daemon.live_run import LiveRun
from ..daemon.orchestrator import Swarm
from .live_check import check_live

CLASSES = ("drop", "latency", "kill", "restart", "join", "leave", "partition")
#: How fast (units a second) the robots drive.
SPEED = 40.0


def schedule(cls: str, scn_doc: dict[str, Any], seed: int) -> tuple[dict[str, Any], list[LiveEvent]]:
    """The swarm options (keywords of :class:`SwarmOptions`) and the events of class ``cls``."""
    if cls not in CLASSES:
        raise ValueError(f"classes: unknown class '{cls}' (known: {', '.join(CLASSES)})")
    rng = np.random.default_rng([CLASSES.index(cls), seed])
    ids = [a["id"] for a in scn_doc["agents"]]
    victim = str(rng.choice(ids[1:]))
    dim = len(scn_doc["agents"][0]["start"])

    def task(tid: str) -> dict[str, Any]:
        return {"id": tid, "position": [round(float(x), 2) for x in rng.uniform(0, 100, dim)], "reward": 30.0}

    events = [
        LiveEvent(0.3, "add", [task("n1"), task("n2")]),
        LiveEvent(0.8, "cancel", ["n2"]),
        LiveEvent(2.0, "add", [task("n3")]),
    ]
    opts: dict[str, Any] = {}
    if cls == "drop":
        opts = {"drop": 0.3}
    elif cls == "latency":
        opts = {"latency_ms": 50.0, "jitter_ms": 20.0}
    elif cls in ("kill", "leave"):
        events.append(LiveEvent(1.2, cls, victim))
    elif cls == "restart":
        events += [LiveEvent(1.2, "kill", victim), LiveEvent(2.4, "restart", victim)]
    elif cls == "partition":
        order = [str(a) for a in rng.permutation(ids)]
        half = len(order) // 2
        groups = (tuple(sorted(order[:half])), tuple(sorted(order[half:])))
        events += [LiveEvent(0.6, "partition", groups), LiveEvent(2.6, "heal", True)]
    else:  # join
        start = [round(float(x), 2) for x in rng.uniform(0, 100, dim)]
        events.append(LiveEvent(1.2, "join", {"id": "r9", "start": start, "energy": 400.0}))
    return opts, sorted(events, key=lambda e: e.at_s)


def run_one(cls: str, *, agents: int = 4, tasks: int = 12, seed: int = 0, timeout_s: float = 30.0) -> dict[str, Any]:
    """One run of class ``cls``: a fresh swarm, its live run, the independent check, as one row."""
    scn = generate("uniform", agents, tasks, seed)
    doc = scn.to_json()
    kwargs, events = schedule(cls, doc, seed)
    name = f"live-{cls}-{seed}-{secrets.token_hex(3)}"
    opts = SwarmOptions(swarm=name, seed=seed, timeout_s=timeout_s, progress=False, startup_timeout_s=60.0, **kwargs)
    t0 = time.monotonic()
    problems: list[str] = []
    live: dict[str, Any] = {}
    try:
        with Swarm(scn.agent_ids, opts) as swarm:
            result, code = swarm.run(scn, opts)
            if code != 0:
                problems.append(f"the first result exited {code}: {result['verdict']['reasons']}")
            else:
                run = LiveRun(swarm, tuple(events), SPEED, timeout_s)
                live = run.run()
                rows = [_with_args(r, ev) for r, ev in zip(live["events"], events)]  # one row per event, in order
                for ev in events:
                    if ev.kind == "join":
                        doc["agents"].append({**ev.args, "energy_per_distance": 1.0})
                problems += check_live(doc, run.trace, rows)
                problems += [f"live run: {v}" for v in live["violations"] if v not in problems]
    except (TimeoutError, RuntimeError, ConnectionError, OSError) as exc:
        problems.append(f"run failed: {exc}")
    return {
        "class": cls,
        "seed": seed,
        "ok": not problems,
        "problems": "; ".join(problems[:5]),
        "events": len(live.get("events", [])),
        "done": sum(len(v) for v in live.get("done", {}).values()),
        "banked": live.get("banked"),
        "wall_s": round(time.monotonic() - t0, 3),
        "agree_s": [r.get("elapsed_s") for r in live.get("events", [])],
        **(_apart(run.trace, live.get("events", [])) if cls == "partition" and live else {}),
    }


def _apart(trace: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """What showed of a partition: the views, from its put to its heal, whose live agents' agreed
    plans carried two digests (``split_views``), and the tasks seen in plans on both sides at once
    (``both_sides``)."""
    start = next((r["t_s"] for r in rows if r["event"] == "partition"), None)
    end = next((r["t_s"] + (r.get("elapsed_s") or 0.0) for r in rows if r["event"] == "heal"), float("inf"))
    groups: list[list[str]] = next((r["what"] for r in rows if r["event"] == "partition"), [])
    side = {a: k for k, g in enumerate(groups) for a in g}
    views, both = 0, set[str]()
    for v in trace:
        if start is None or not start <= v["t_s"] <= end:
            continue
        live = {a: r for a, r in v["agents"].items() if r["state"] == "live"}
        views += len({r["digest"] for r in live.values() if r["agreed"]}) > 1
        held: dict[str, set[int]] = {}
        for a, r in live.items():
            for t in r["plan"]:
                held.setdefault(t, set()).add(side.get(a, -1))
        both |= {t for t, s in held.items() if len(s) > 1}
    return {"split_views": views, "both_sides": len(both)}


def _with_args(row: dict[str, Any], ev: LiveEvent) -> dict[str, Any]:
    """A live run's row with what its event asked: the task objects an ``add`` added, the ids a
    ``cancel`` retired (the checker judges them, a refused event's row names none)."""
    if ev.kind == "add":
        return {**row, "tasks": ev.args}
    if ev.kind == "cancel":
        return {**row, "what": list(ev.args)}
    return row


def run_campaign(
    *,
    classes: Sequence[str] = CLASSES,
    runs: int = 20,
    agents: int = 4,
    tasks: int = 12,
    seed: int = 0,
    timeout_s: float = 30.0,
    on_row: Callable[[dict[str, Any], int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``runs`` seeds x ``classes``, interleaved seed by seed; ``on_row(row, done, total)`` after each."""
    for cls in classes:
        schedule(cls, generate("uniform", agents, tasks, seed).to_json(), seed)  # unknown classes fail first
    rows: list[dict[str, Any]] = []
    for s in range(seed, seed + runs):
        for cls in classes:
            rows.append(run_one(cls, agents=agents, tasks=tasks, seed=s, timeout_s=timeout_s))
            if on_row is not None:
                on_row(rows[-1], len(rows), runs * len(classes))
    return rows
