"""Task events on a running swarm: how long until the swarm agreed on a new task's owner, or on a
cancelled task's absence (docs/live.md).

    python benchmarks/bench_live.py                            # 10 x 50, 20 adds and 10 cancels
    python benchmarks/bench_live.py --events 40 --drop 0.3     # at 30 % drop
    python benchmarks/bench_live.py --settle-ms 30 --json
    python benchmarks/bench_live.py --heuristic H1             # the bids of swarm run's default

A real swarm over Zenoh on loopback (the agents ``swarm run`` spawns: the daemon of a hand-started
``aicbba agent``) runs one mission to agreement; then this script applies task events one at a
time the way ``aicbba task add`` / ``cancel`` do (``daemon/tasks.py``: child mission derived from
the one the agents hold, put and served) from its own session, without the command's process
start-up. Each event is timed from its first put to the agreement (every live agent's plan of the
child mission, agreed, one digest, no task in two plans). Events alternate: two adds (a task at a
random place, reward 20-80), then one cancel of a random current task. Each agreed allocation is
checked: the new task in at most one plan and the cancelled one in none. Then ``--done`` times a
robot (``aicbba_daemon.client.Robot`` on the script's session) starts the first task of a live
agent's plan and, once its plan says executing, reports it done: timed from the done's put to
the task being in no agent's plan (``done_s``) and to the swarm's agreement again
(``done_agreed_s``). Last, ``--kill`` times a takeover: a robot starts the first task of a live
agent's plan, the agent's process is SIGKILLed, and the time from the kill to another live agent
holding the task in an agreed view is ``takeover_s``, next to the mission's takeover delay (one
heartbeat timeout, ``takeover_delay_s``); a task no survivor took and still open, agreed, 8 s on
is ``left_open``, and ``left_open_with_room`` counts those a survivor's path had room for as it
was (a survivor bids for a freed task against its own tasks too, so a task is left open when it
fits nowhere and is worth less to every survivor than what it would displace). Reported:
median, p95 and max of the time per kind, how many new tasks found an owner, failures, and
for adds and cancels the CPU each event cost between its first put and the agreement, summed
over the agent processes (``/proc``, clock ticks of 10 ms per process, averaged over the events)
and the script's own: wall time per CPU time, comparable from one machine to another.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.client import Robot  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.core.model import Scenario  # noqa: E402
from aicbba_daemon.core.scoring import path_problems  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.live_view import SwarmWatch  # noqa: E402
from aicbba_daemon.daemon.orchestrator import Swarm  # noqa: E402
from aicbba_daemon.daemon.tasks import announce, child_mission, took  # noqa: E402
from aicbba_daemon.transport.plans import Progress, encode_progress  # noqa: E402

#: A killed agent's executing task still open and agreed this long after the kill counts as left
#: open, not as a failed takeover; ``left_open_with_room`` counts those that a survivor's path could
#: have taken as it is (judged from the scenario alone, :func:`with_room`): none should.
OPEN_AFTER_S = 8.0


def pct(xs: list[float], q: float) -> float:
    return round(float(np.percentile(xs, q)), 4) if xs else float("nan")


def first_planned(view: dict) -> tuple[str, str]:
    """The first live agent (by id) with a task in its plan, and that task; LookupError when none has one."""
    for aid, row in sorted(view["agents"].items()):
        if row["state"] == "live" and row["plan"]:
            return aid, row["plan"][0]
    raise LookupError("no live agent has a task left in its plan")


def robot_done(sw: Swarm, watch: SwarmWatch, times: dict[str, list[float]]) -> None:
    """One robot's started then done on the first task of a live agent's plan (see the module doc)."""
    assert sw.transport is not None
    aid, task = first_planned(watch.view())
    robot = Robot(aid, swarm=sw.keys.swarm, transport=sw.transport)
    robot.started(task)
    t0 = time.monotonic()
    robot.transport.put(sw.keys.progress(aid), done_message(robot, task))
    out_at = None
    while time.monotonic() - t0 < 10.0:
        view = watch.view()
        if (
            out_at is None
            and not any(task in v["plan"] for v in view["agents"].values())
            and task in view["agents"][aid]["done"]
        ):
            out_at = time.monotonic() - t0
        if out_at is not None and took(view, None):
            times["done"].append(out_at)
            times["done_agreed"].append(time.monotonic() - t0)
            return
        time.sleep(0.002)
    raise TimeoutError(f"{task} of {aid}: not out of every plan and agreed within 10 s")


def takeover(sw: Swarm, watch: SwarmWatch, times: dict[str, list[float]]) -> None:
    """A robot starts a task, its agent is SIGKILLed: the time until another agent holds it, agreed."""
    assert sw.procs is not None
    aid, task = first_planned(watch.view())
    Robot(aid, swarm=sw.keys.swarm, transport=sw.transport).started(task)
    t0 = time.monotonic()
    sw.procs.kill(aid)
    while time.monotonic() - t0 < 30.0:
        view = watch.view()
        owner = view["tasks"].get(task, {}).get("owner")
        if owner not in (None, aid) and view["agents"][aid]["state"] != "live" and took(view, None):
            times["takeover"].append(time.monotonic() - t0)
            return
        if (
            time.monotonic() - t0 > OPEN_AFTER_S
            and owner is None
            and not view["tasks"][task]["holders"]
            and took(view, None)
        ):
            times["left_open"].append(time.monotonic() - t0)  # agreed, and no survivor took it
            held = watch.held(watch.mission() or "")
            if held is not None and (room := with_room(held[1], view, task)):
                times["left_open_with_room"].append(len(room))  # a survivor could have taken it as it is
            return
        watch.wait(0.05)
    raise TimeoutError(f"{task} of the killed {aid}: not taken over within 30 s")


def agents_cpu_s(sw: Swarm) -> float:
    """The CPU seconds (user and system) the swarm's live agent processes used so far (Linux's
    ``/proc/PID/stat``; a process that exited counts no more)."""
    total = 0
    for proc in sw.procs.procs.values() if sw.procs is not None else ():
        try:
            fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            continue
    return total / os.sysconf("SC_CLK_TCK")


def with_room(scn: Scenario, view: dict, task: str) -> list[str]:
    """The live agents whose path (their finished tasks first, then their plan) could take
    ``task`` at some position within their budget and capacity, judged from the scenario alone."""
    p, j = scn.problem, scn.task_index[task]
    room = []
    for aid, row in view["agents"].items():
        if row["state"] != "live" or aid not in scn.agent_index:
            continue
        i = scn.agent_index[aid]
        done = [scn.task_index[t] for t in row["done"] if t in scn.task_index]
        plan = [scn.task_index[t] for t in row["plan"] if t in scn.task_index]
        if any(not path_problems(p, i, done + plan[:at] + [j] + plan[at:]) for at in range(len(plan) + 1)):
            room.append(aid)
    return room


def done_message(robot: Robot, task: str) -> bytes:
    """The progress message ``Robot.done`` puts (put here once, so that the script times it)."""
    plan = robot.plan()
    return encode_progress(Progress(agent=robot.agent, mission=plan.mission, event="done", task=task))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="10x50")
    ap.add_argument("--events", type=int, default=30)
    ap.add_argument("--done", type=int, default=10, help="robot done events after the task events")
    ap.add_argument("--kill", type=int, default=3, help="takeovers of an executing task after the done events")
    ap.add_argument("--drop", type=float, default=0.0)
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--settle-ms", type=float, default=None, help="the mission's quiet period (default: the swarm's)")
    ap.add_argument("--replan", default="keep")
    ap.add_argument("--heuristic", default="H2", help="the agents' bids (H2: every new task finds an owner)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    n, m = (int(x) for x in args.size.split("x"))
    scn = generate("uniform", n, m, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    opts = SwarmOptions(
        heuristic=args.heuristic,
        drop=args.drop,
        latency_ms=args.latency_ms,
        settle_ms=args.settle_ms,
        timeout_s=60.0,
        progress=False,
    )
    times: dict[str, list[float]] = {
        "add": [],
        "cancel": [],
        "done": [],
        "done_agreed": [],
        "takeover": [],
        "left_open": [],
        "left_open_with_room": [],
    }
    cpu: dict[str, list[float]] = {"add": [], "cancel": []}  # agents' CPU s per event, the script's
    owned = failures = 0
    problems: list[str] = []
    with Swarm(scn.agent_ids, opts) as sw:
        _, code = sw.run(scn, opts)
        assert code == 0, f"the first mission exited {code}"
        assert sw.transport is not None
        watch = SwarmWatch(sw.transport, sw.keys).start()
        watch.settled_in(3.0)
        for k in range(args.events):
            mission = watch.mission()
            held = watch.held(mission) if mission else None
            assert held is not None, "no agent told its mission"
            parent = held[0]
            if k % 3 == 2:
                tasks = [t["id"] for t in parent.scenario["tasks"]]
                gone = tasks[int(rng.integers(len(tasks)))]
                child, kind, tid = child_mission(parent, cancel=[gone], replan=args.replan), "cancel", gone
            else:
                tid = f"live{k}"
                pos = [float(x) for x in rng.uniform(0, 100, 2)]
                task = {"id": tid, "position": pos, "reward": float(rng.uniform(20, 80))}
                child, kind = child_mission(parent, add=[task], replan=args.replan), "add"
            c0, s0 = agents_cpu_s(sw), time.process_time()
            ok, elapsed, view = announce(sw.transport, sw.keys, watch, child, args.timeout)
            cpu[kind] += [agents_cpu_s(sw) - c0, time.process_time() - s0]
            if not ok:
                failures += 1
                continue
            times[kind].append(elapsed)
            holders = [a for a, v in view["agents"].items() if tid in v["plan"]]
            if kind == "add":
                owned += bool(holders)
                if len(holders) > 1:
                    problems.append(f"{tid} in plans of {holders}")
            elif holders or tid in view["tasks"]:
                problems.append(f"cancelled {tid} still in {holders or 'the task list'}")
        for _ in range(args.done):
            try:
                robot_done(sw, watch, times)
            except (TimeoutError, LookupError) as exc:
                failures += 1
                problems.append(f"done: {exc}")
        for _ in range(args.kill):
            try:
                takeover(sw, watch, times)
            except (TimeoutError, LookupError) as exc:
                failures += 1
                problems.append(f"takeover: {exc}")
        held = watch.held(watch.mission() or "")
        delay = held[0].dead_ms / 1000.0 if held else None
    out = {
        "takeover_delay_s": delay,
        "size": args.size,
        "heuristic": args.heuristic,
        "drop": args.drop,
        "latency_ms": args.latency_ms,
        "settle_ms": opts.timing(n)[0],
        "replan": args.replan,
        "events": args.events,
        "failures": failures,
        "problems": problems,
        "new_tasks_owned": owned,
        **{
            f"{kind}_s": {"n": len(xs), "median": pct(xs, 50), "p95": pct(xs, 95), "max": pct(xs, 100)}
            for kind, xs in times.items()
        },
        "mean_add_s": round(statistics.fmean(times["add"]), 4) if times["add"] else None,
        **{
            f"{kind}_cpu_ms": {
                "agents": round(1000 * statistics.fmean(xs[0::2]), 1),
                "script": round(1000 * statistics.fmean(xs[1::2]), 1),
            }
            for kind, xs in cpu.items()
            if xs
        },
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, val in out.items():
            print(f"{key:>16}: {val}")
    return 0 if not failures and not problems else 1


if __name__ == "__main__":
    sys.exit(main())
