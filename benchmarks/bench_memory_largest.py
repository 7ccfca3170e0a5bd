"""One real agent through the largest mission the caps allow (256 agents x 700 tasks): its memory.

    python benchmarks/bench_memory_largest.py [--seconds 20] [--json]

A router on loopback, one agent daemon process (``aicbba_daemon.daemon.entry``, the same daemon
as ``aicbba agent``), and this script as the other 255 agents and the orchestrator: it publishes
the mission, then puts every other agent's real bid (each one's first step, by the engine) once
per period with fresh stamps for ``--seconds``, so the agent decodes, checks and steps on 255
neighbours' bids of 10 KB each. Reported: the agent's resident memory (VmRSS, sampled every
50 ms) idle before the mission, its peak through it, 5 s after the traffic stopped (the mission
still current), and 5 s after a 1 x 5 mission replaced it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicbba_daemon.core.cbba import CbbaEngine  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.orchestrator import make_mission  # noqa: E402
from aicbba_daemon.daemon.router import loopback_router  # noqa: E402
from aicbba_daemon.transport.keys import SwarmKeys  # noqa: E402
from aicbba_daemon.transport.wire import encode_bid, encode_mission  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    scn = generate("uniform", 256, 700, seed=1)
    keys = SwarmKeys(f"largest-{os.getpid()}")
    transport, endpoint = loopback_router()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", "a0", "--swarm", keys.swarm, "-e", endpoint]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not transport.token_live(keys.alive("a0"), 0.5):
            assert time.monotonic() < deadline and proc.poll() is None, "the agent did not start"
        time.sleep(2.0)
        idle = rss_kb(proc.pid)
        mission = make_mission(scn, SwarmOptions(heuristic="H2"))
        payload = encode_mission(mission)
        transport.serve(keys.mission, lambda: payload)
        transport.put(keys.mission, payload)
        msgs = [CbbaEngine(scn.problem, i, "H2") for i in range(1, scn.n_agents)]
        msgs = [e.message(e.step(e.initial_state(), [], 1, frozenset())[0]) for e in msgs]
        peak, t_end, period = idle, time.monotonic() + args.seconds, mission.period_ms / 1000
        next_put = 0.0
        while time.monotonic() < t_end:
            now = time.monotonic()
            if now >= next_put:
                stamp = int(time.time() * 1000)
                for msg in msgs:
                    s = msg.s.copy()
                    s[msg.sender] = stamp
                    transport.put(
                        keys.bid(scn.agent_ids[msg.sender]), encode_bid(replace(msg, s=s), mission.mission_id)
                    )
                next_put = now + period
            peak = max(peak, rss_kb(proc.pid))
            time.sleep(0.05)
        time.sleep(5.0)
        after = rss_kb(proc.pid)
        small = make_mission(generate("uniform", 1, 5, seed=2), SwarmOptions(heuristic="H2"))
        payload = encode_mission(small)  # a small mission replaces the largest: what stays
        transport.put(keys.mission, payload)
        time.sleep(5.0)
        replaced = rss_kb(proc.pid)
        alive = proc.poll() is None
        bid_bytes = len(encode_bid(msgs[0], mission.mission_id))
    finally:
        proc.terminate()
        proc.wait(10)
        transport.close()
    out = {
        "mission": "256 x 700",
        "bid_bytes": bid_bytes,
        "idle_mb": round(idle / 1024, 1),
        "peak_mb": round(peak / 1024, 1),
        "after_mb": round(after / 1024, 1),
        "after_a_small_mission_mb": round(replaced / 1024, 1),
        "agent_alive_at_the_end": alive,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"one agent, 256 x 700, 255 neighbours' bids of {bid_bytes} B once a period for {args.seconds:g} s: "
            f"idle {out['idle_mb']} MB, peak {out['peak_mb']} MB, {out['after_mb']} MB 5 s after, "
            f"{out['after_a_small_mission_mb']} MB 5 s after a 1 x 5 mission replaced it (alive: {alive})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
