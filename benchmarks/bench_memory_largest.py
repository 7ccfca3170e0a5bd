"""One real agent through the largest mission the caps allow (256 agents x 700 tasks): its memory.

    python benchmarks/bench_memory_largest.py [--tls] [--seconds 20] [--settle 5] [--json]
    python benchmarks/bench_memory_largest.py --agents 128 --tasks 700   # a smaller mission

A router session on loopback in this process, one agent daemon process
(``aicbba_daemon.daemon.entry``, the same daemon as ``aicbba agent``), and a client session of
this script playing the other agents and the orchestrator: it publishes the mission, then puts
every other agent's real bid (each one's first step, by the engine) once per period with fresh
stamps for ``--seconds``, so the agent decodes, checks and steps on 255 neighbours' bids of
10 KB each. Reported: the agent's resident memory (VmRSS, sampled every 50 ms) idle before the
mission (2 s after it came up), its peak through it, ``--settle`` (5) s after the traffic stopped
(the mission still current), and as long after a 1 x 5 mission replaced it (once the agent
reported a status of it); and the agent's own counters once the traffic stopped (asked for:
bids received, delivered to its steps, refused as invalid).

``--tls``: the files of ``aicbba deploy init`` (its CA, certificates and configs, made by
:func:`aicbba_daemon.deploy.init` for the agent ``a0``), the router and the agent over mutual
TLS with the access control on; the agent runs with its ``a0.json5`` as an operator's would.
The simulated agents use the orchestrator's identity, and the router's rule set is the deploy
code's plus one policy built here for the bench only (:func:`bench_router_config`): that identity
may also put every agent's ``bid/*`` key. So the access control stays on the path of the
agent's traffic, as in a deployment (without these rules the agent receives no bid at all),
while one session stands for 255 agents, which under the users' rules would take 255 identities
and sessions; what ``deploy init`` writes for users is unchanged. Without ``--tls``: plain TCP
endpoints, the same sessions.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aicbba_daemon.core.cbba import CbbaEngine  # noqa: E402
from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.daemon.config import SwarmOptions  # noqa: E402
from aicbba_daemon.daemon.orchestrator import make_mission  # noqa: E402
from aicbba_daemon.daemon.router import LOOPBACK_ATTEMPTS, free_port  # noqa: E402
from aicbba_daemon.deploy.acl import ORCHESTRATOR, prefix  # noqa: E402
from aicbba_daemon.deploy.init import init, router_config  # noqa: E402
from aicbba_daemon.transport.beats import encode_ask  # noqa: E402
from aicbba_daemon.transport.keys import SwarmKeys  # noqa: E402
from aicbba_daemon.transport.wire import (  # noqa: E402
    MAX_MISSION_AGENTS,
    MAX_MISSION_TASKS,
    decode_status,
    encode_bid,
    encode_mission,
)
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport  # noqa: E402

AGENT = "a0"
#: The agent's counters reported (from its last status of the large mission).
COUNTERS = ("bids_received", "delivered", "repeats", "superseded", "overflow", "invalid")


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def bench_router_config(endpoint: str, swarm: str) -> dict[str, Any]:
    """The router config of ``deploy init`` for ``a0`` plus the bench's policy: the orchestrator's
    identity may also put every agent's bid (and learn who subscribes to bids)."""
    conf = router_config(endpoint, [AGENT], swarm)
    p, acl = prefix(swarm), conf["access_control"]
    rules = [
        {"id": "bench-puts-every-bid", "permission": "allow", "flows": ["ingress"], "messages": ["put"]},
        {"id": "bench-learns-bid-subscribers", "permission": "allow", "flows": ["egress"]},
    ]
    rules[0]["key_exprs"] = rules[1]["key_exprs"] = [f"{p}/bid/*"]
    rules[1]["messages"] = ["declare_subscriber"]
    acl["rules"] += rules
    acl["policies"].append({"id": "bench-plays-agents", "rules": [r["id"] for r in rules], "subjects": [ORCHESTRATOR]})
    return conf


def _open(kind: str, d: Path, swarm: str) -> tuple[ZenohTransport, ZenohOptions, list[str]]:
    """The router session on a free loopback port (retried when another process takes the port
    first); the player's session options and the agent's connection flags."""
    for attempt in range(LOOPBACK_ATTEMPTS):
        endpoint = f"{kind}/127.0.0.1:{free_port()}"
        if kind == "tls":
            init([AGENT], endpoint, d, swarm=swarm, force=True)
            (d / "bench-router.json5").write_text(json.dumps(bench_router_config(endpoint, swarm), indent=2))
            ropts = ZenohOptions(config=str(d / "bench-router.json5"))
            player, flags = ZenohOptions(config=str(d / f"{ORCHESTRATOR}.json5")), ["-c", str(d / f"{AGENT}.json5")]
        else:
            ropts = ZenohOptions(mode="router", listen=(endpoint,), no_multicast_scouting=True)
            player = ZenohOptions(connect=(endpoint,), no_multicast_scouting=True)
            flags = ["-e", endpoint, "--no-multicast-scouting"]
        try:
            return ZenohTransport.open(ropts, default_mode="router"), player, flags
        except ConnectionError:
            if attempt == LOOPBACK_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


@contextmanager
def rig(kind: str, swarm: str) -> Iterator[tuple[ZenohTransport, subprocess.Popen[bytes]]]:
    """The router, the agent process (connected, its alive token seen) and the player's session;
    the agent is stopped and both sessions closed on exit."""
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        router, popts, flags = _open(kind, Path(tmp), swarm)
        player = proc = None
        try:
            player = ZenohTransport.open(popts)
            env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
            cmd = [sys.executable, "-m", "aicbba_daemon.daemon.entry", "--id", AGENT, "--swarm", swarm, *flags]
            cmd += ["--exit-with-parent", str(os.getpid())]
            proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            deadline = time.monotonic() + 60
            while not player.token_live(SwarmKeys(swarm).alive(AGENT), 0.5):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError(f"the agent did not start ({kind})")
            yield player, proc
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait(10)
            if player is not None:
                player.close()
            router.close()


class Peak(threading.Thread):
    """The largest VmRSS of ``pid``, sampled every 50 ms until :meth:`stop`."""

    def __init__(self, pid: int) -> None:
        super().__init__(daemon=True)
        self.pid, self.kb, self.halt = pid, rss_kb(pid), threading.Event()
        self.start()

    def run(self) -> None:
        while not self.halt.wait(0.05):
            self.kb = max(self.kb, rss_kb(self.pid))

    def stop(self) -> int:
        self.halt.set()
        self.join(5)
        return self.kb


def measure(kind: str, n_agents: int, n_tasks: int, seconds: float, settle_s: float = 5.0) -> dict[str, Any]:
    """Run the agent through an ``n_agents`` x ``n_tasks`` mission over ``kind`` (tls|tcp), ``seconds``
    of traffic; its VmRSS ``settle_s`` after the traffic and after the small mission: the figures."""
    scn = generate("uniform", n_agents, n_tasks, seed=1)
    keys = SwarmKeys(f"largest-{os.getpid()}-{secrets.token_hex(2)}")
    statuses: deque[bytes] = deque(maxlen=64)
    with rig(kind, keys.swarm) as (player, proc):
        player.subscribe(keys.status(AGENT), lambda _key, payload: statuses.append(payload))
        time.sleep(2.0)  # the idle baseline is taken 2 s after the agent came up (a measurement point)
        idle = rss_kb(proc.pid)
        mission = make_mission(scn, SwarmOptions(heuristic="H2"))
        payload = encode_mission(mission)
        player.serve(keys.mission, lambda: payload)
        player.put(keys.mission, payload)
        engines = [CbbaEngine(scn.problem, i, "H2") for i in range(1, scn.n_agents)]
        msgs = [e.message(e.step(e.initial_state(), [], 1, frozenset())[0]) for e in engines]
        peak, period = Peak(proc.pid), mission.period_ms / 1000
        next_put = time.monotonic()
        t_end = next_put + seconds
        while next_put < t_end:  # every neighbour's bid once a period, stamped now
            stamp = int(time.time() * 1000)
            for msg in msgs:
                s = msg.s.copy()
                s[msg.sender] = stamp
                player.put(keys.bid(scn.agent_ids[msg.sender]), encode_bid(replace(msg, s=s), mission.mission_id))
            next_put += period
            time.sleep(max(0.0, min(next_put, t_end) - time.monotonic()))
        time.sleep(settle_s)
        peak_kb, after = peak.stop(), rss_kb(proc.pid)
        counters = asked_counters(player, keys, statuses, mission.mission_id, scn.n_agents, scn.n_tasks)
        small = make_mission(generate("uniform", 1, 5, seed=2), SwarmOptions(heuristic="H2"))
        payload = encode_mission(small)  # a small mission replaces the largest: what stays
        player.put(keys.mission, payload)
        deadline = time.monotonic() + 30
        while last_counters(statuses, small.mission_id, 1, 5) is None:
            if time.monotonic() > deadline:
                raise RuntimeError("the agent never reported a status of the small mission")
            time.sleep(0.05)
        time.sleep(settle_s)
        replaced = rss_kb(proc.pid)
        alive = proc.poll() is None
    return {
        "transport": kind,
        "mission": f"{n_agents} x {n_tasks}",
        "seconds": seconds,
        "settle_s": settle_s,
        "bid_bytes": len(encode_bid(msgs[0], mission.mission_id)) if msgs else 0,
        "idle_mb": round(idle / 1024, 1),
        "peak_mb": round(peak_kb / 1024, 1),
        "after_mb": round(after / 1024, 1),
        "after_a_small_mission_mb": round(replaced / 1024, 1),
        "agent": counters,
        "agent_alive_at_the_end": alive,
    }


def asked_counters(
    player: ZenohTransport, keys: SwarmKeys, statuses: deque[bytes], mission_id: str, n_agents: int, n_tasks: int
) -> dict[str, int] | None:
    """Ask the agent for its status (statuses go out on change) and wait for a new one, at most
    10 s; the counters of the newest status of ``mission_id``."""
    statuses.clear()
    deadline, next_ask = time.monotonic() + 10, 0.0
    while not statuses and time.monotonic() < deadline:
        if time.monotonic() >= next_ask:
            player.put(keys.ask, encode_ask(mission_id))
            next_ask = time.monotonic() + 1.0
        time.sleep(0.05)
    return last_counters(statuses, mission_id, n_agents, n_tasks)


def last_counters(statuses: Iterable[bytes], mission_id: str, n_agents: int, n_tasks: int) -> dict[str, int] | None:
    """The chosen counters of the newest status of ``mission_id`` among ``statuses`` (None: none)."""
    for data in reversed(list(statuses)):
        try:
            st = decode_status(data, mission=mission_id, n_agents=n_agents, n_tasks=n_tasks)
        except Exception:  # a status of another mission
            continue
        return {k: int(st.counters.get(k, 0)) for k in COUNTERS}
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tls", action="store_true", help="mutual TLS and access control (deploy init's files)")
    ap.add_argument("--agents", type=int, default=MAX_MISSION_AGENTS)
    ap.add_argument("--tasks", type=int, default=MAX_MISSION_TASKS)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--settle", type=float, default=5.0, help="seconds before the 'after' figures (default 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not 2 <= args.agents <= MAX_MISSION_AGENTS:
        ap.error(f"--agents: must be in 2..{MAX_MISSION_AGENTS} (got {args.agents})")
    if not 1 <= args.tasks <= MAX_MISSION_TASKS:
        ap.error(f"--tasks: must be in 1..{MAX_MISSION_TASKS} (got {args.tasks})")
    for name in ("seconds", "settle"):
        if getattr(args, name) <= 0:
            ap.error(f"--{name}: must be positive (got {getattr(args, name):g})")
    out = measure("tls" if args.tls else "tcp", args.agents, args.tasks, args.seconds, args.settle)
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"one agent over {out['transport']}, {out['mission']}, {args.agents - 1} neighbours' bids of "
            f"{out['bid_bytes']} B once a period for {args.seconds:g} s: idle {out['idle_mb']} MB, peak "
            f"{out['peak_mb']} MB, {out['after_mb']} MB {args.settle:g} s after, "
            f"{out['after_a_small_mission_mb']} MB {args.settle:g} s after a 1 x 5 mission replaced it "
            f"(alive: {out['agent_alive_at_the_end']}; agent: {out['agent']})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
