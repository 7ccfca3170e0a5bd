"""The in-process live campaign (``aicbba_daemon/sim/live_runs.py``): 1000 seeded random event
streams (task adds and cancels, robots' started, done, failed and reports, joins and leaves) on
small scenarios of every family, heuristic and replan policy, each outcome checked against the
live rules by a checker that knows only the events and the paths. The counts are printed
(``pytest -s`` shows them)."""

from __future__ import annotations

import time
from collections import Counter

from aicbba_daemon.core.generate import generate
from aicbba_daemon.sim.live import LiveSimulation
from aicbba_daemon.sim.live_runs import KINDS, LiveRules, run_stream

RUNS = 1000


def test_thousand_seeded_live_missions_keep_the_live_rules() -> None:
    t0 = time.perf_counter()
    kinds: Counter[str] = Counter()
    drawn: Counter[str] = Counter()
    takeovers = [0, 0]
    failures = []
    for seed in range(RUNS):
        info, problems = run_stream(seed)
        kinds.update(e[0] for e in info["events"])
        drawn.update((info["heuristic"], info["policy"]))
        for _, owner in info["takeovers"]:
            takeovers[owner is None] += 1
        if problems:
            failures.append((seed, info["family"], info["size"], info["heuristic"], info["policy"], problems[:3]))
    wall = time.perf_counter() - t0
    print(
        f"\n{RUNS} live runs: {RUNS - len(failures)} kept every rule; events {dict(kinds)}; "
        f"a left robot's executing task taken over {takeovers[0]}, left open {takeovers[1]}; {wall:.1f} s"
    )
    assert failures == []
    assert set(kinds) == set(KINDS) and min(kinds.values()) >= 50  # every kind of event, many times
    assert all(drawn[x] >= 100 for x in ("H1", "H2", "H3", "H4", "keep", "last:1", "full"))
    assert takeovers[0] >= 20


def test_the_same_seed_gives_the_same_live_run() -> None:
    for seed in range(15):
        assert run_stream(seed) == run_stream(seed)


def test_the_checker_sees_each_broken_rule() -> None:
    """The checker is not vacuous: each rule, broken by hand on a real outcome, is reported."""
    scn = generate("uniform", 3, 8, seed=4)
    live = LiveSimulation(scn, "H2")
    holder = next(i for i, p in enumerate(live.outcome.paths) if p)
    aid, other = scn.agent_ids[holder], scn.agent_ids[(holder + 1) % 3]
    task = scn.task_ids[live.outcome.paths[holder][0]]
    ev = live.progress("started", aid, task)
    assert LiveRules(executing={task: aid}).problems(live, ev) == []
    broken = {
        "moved": LiveRules(executing={task: other}),
        "cancelled": LiveRules(cancelled={task}),
        "done": LiveRules(done={task: other}),
        "failed": LiveRules(failed={(aid, task)}),
        "left": LiveRules(left={aid}),
    }
    for rule, rules in broken.items():
        assert rules.problems(live, ev), rule
