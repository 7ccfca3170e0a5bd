"""Steps and broadcasts of asynchronous agent daemons, with and without gathering (in-process).

    python benchmarks/bench_gather.py                 # 50 x 200, seeds 1-3, 3 agents per ms
    python benchmarks/bench_gather.py --agents 10 --tasks 50 --per-ms 2 --json

Real agent daemons (``AgentDaemon``) on an in-memory bus, one thread, a fake clock: each
simulated millisecond ``--per-ms`` agents drawn at random take one tick, as on a machine whose
cores are shared by many agents. CPU cost is not modelled; what is counted is the work the
protocol asks for: the largest number of engine steps of an agent, and the broadcasts, until
every agent is settled on the same digest. Gathering off means ``GATHER_FRACTION = 0`` (an
agent steps on whatever is due, as before gathering existed).
"""

from __future__ import annotations

import argparse
import json
import random
import statistics

from aicbba_daemon.core.cbba import digest
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig, SwarmOptions
from aicbba_daemon.session import gather as mission_mod
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, encode_mission


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def run(n_agents: int, n_tasks: int, seed: int, per_ms: int, limit_s: float = 30.0) -> dict[str, float]:
    """One mission to agreement; the simulated time, the most steps of an agent, the broadcasts."""
    scn = generate("uniform", n_agents, n_tasks, seed)
    keys, bus, clock = SwarmKeys(f"bench{seed}"), MemoryBus(), Clock()
    settle, period, dead = SwarmOptions().timing(n_agents)
    mission = Mission(
        mission_id="m1",
        scenario=scn.to_json(),
        algorithm="cbba",
        heuristic="H1",
        seed=0,
        fault={},
        settle_ms=settle,
        period_ms=period,
        dead_ms=dead,
    )
    orch = bus.open()
    daemons = []
    for aid in scn.agent_ids:
        d = AgentDaemon(AgentConfig(id=aid, swarm=keys.swarm), bus.open(), clock=clock, wall=clock)
        d.start()
        daemons.append(d)
    orch.put(keys.mission, encode_mission(mission))
    rng = random.Random(seed)
    t0 = clock.t

    def agreed() -> bool:
        runs = [d.run_ for d in daemons]
        return all(r is not None and r.settled for r in runs) and len({digest(r.state) for r in runs}) == 1

    while not agreed() and clock.t - t0 < limit_s:
        clock.t += 0.001
        for d in rng.sample(daemons, per_ms):
            d.tick(0)
    out = {
        "agreed": float(agreed()),
        "sim_s": clock.t - t0,
        "max_steps": float(max(d.run_.state.steps for d in daemons if d.run_ is not None)),
        "broadcasts": float(sum(d.loop_counters["bids_sent"] for d in daemons)),
    }
    for t in [orch] + [d.transport for d in daemons]:
        t.close()
    return out


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--per-ms", type=int, default=3, help="agents ticked per simulated millisecond")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    fraction = mission_mod.GATHER_FRACTION
    figures: dict[str, dict[str, float]] = {}
    for label, value in (("gathering off", 0.0), ("gathering on", fraction)):
        mission_mod.GATHER_FRACTION = value
        runs = [run(args.agents, args.tasks, s, args.per_ms) for s in range(1, args.seeds + 1)]
        figures[label] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    mission_mod.GATHER_FRACTION = fraction
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(f"{args.agents} x {args.tasks}, {args.per_ms} agents per simulated ms, medians of {args.seeds} seeds")
        for label, f in figures.items():
            print(
                f"  {label:14s} agreed {f['agreed']:.0f}  simulated {f['sim_s']:.2f} s  "
                f"most steps {f['max_steps']:.0f}  broadcasts {f['broadcasts']:.0f}"
            )
    return figures


if __name__ == "__main__":
    main()
