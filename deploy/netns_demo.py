"""The phases of ``deploy/netns-demo.sh``, run in the namespace of router 0 (see that script).

The orchestrator's own session publishes missions (built with ``make_mission``) and reads the
agents' statuses, while the host's network is changed under the swarm with ``ip`` and
``iptables`` in the demo's namespaces: packet loss on one agent's link, a link cut and restore,
a partition of the two router groups and its healing. Prints each phase's figures (``--json``:
one JSON document).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.config import SwarmOptions
from aicbba_daemon.daemon.monitor import Snapshot, SwarmMonitor
from aicbba_daemon.daemon.orchestrator import make_mission
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.wire import encode_mission
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

PHASE_TIMEOUT_S = 90.0


def sh(*cmd: str) -> None:
    """Run one ``ip``/``iptables`` command; fail loudly."""
    subprocess.run(cmd, check=True, capture_output=True, timeout=30)


class Demo:
    """Missions on the swarm of ``agents`` (ids), watched through ``transport``."""

    def __init__(self, transport: ZenohTransport, swarm: str, agents: list[str], prefix: str, say: Callable) -> None:
        self.t, self.keys, self.ids, self.prefix, self.say = transport, SwarmKeys(swarm), agents, prefix, say
        self.scn = generate("uniform", len(agents), 3 * len(agents), seed=5)
        self.monitor = SwarmMonitor(transport, self.keys, tuple(agents))
        self.payload: bytes | None = None
        transport.serve(self.keys.mission, lambda: self.payload)

    def ns(self, name: str) -> str:
        return f"{self.prefix}-{name}"

    def wait_alive(self, timeout_s: float = 60.0) -> float:
        t0 = time.monotonic()
        while set(self.ids) - self.monitor.alive_ids():
            if time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"not alive: {sorted(set(self.ids) - self.monitor.alive_ids())}")
            time.sleep(0.02)
        return time.monotonic() - t0

    def publish(self) -> None:
        mission = make_mission(self.scn, SwarmOptions(heuristic="H2"))
        self.payload = encode_mission(mission)
        self.monitor.begin(self.scn, mission)
        self.t.put(self.keys.mission, self.payload)

    def wait(self, live: set[int], since: float) -> dict[str, Any]:
        """Until the swarm converged with exactly ``live`` agents: the seconds since ``since``."""
        while True:
            snap = self.monitor.snapshot()
            if snap.converged and snap.live == live:
                return {
                    "converged": True,
                    "time_s": round(time.monotonic() - since, 3),
                    "assignment": self.assignment(snap),
                    "live": sorted(self.ids[i] for i in live),
                }
            if time.monotonic() - since > PHASE_TIMEOUT_S:
                return {
                    "converged": False,
                    "time_s": None,
                    "assignment": self.assignment(snap),
                    "live": sorted(self.ids[i] for i in snap.live),
                }
            time.sleep(0.01)

    def assignment(self, snap: Snapshot) -> dict[str, list[str]]:
        return {
            self.ids[i]: [self.scn.task_ids[j] for j in snap.statuses[i][0].path]
            for i in sorted(snap.live)
            if i in snap.statuses
        }

    def mission(self, live: set[int] | None = None) -> dict[str, Any]:
        t0 = time.monotonic()
        self.publish()
        return self.wait(live if live is not None else set(range(len(self.ids))), t0)

    def loss(self, aid: str, p: float) -> dict[str, Any]:
        """A mission with ``p`` packet loss both ways on ``aid``'s link."""
        rules = [["INPUT", "-i", "eth0"], ["OUTPUT", "-o", "eth0"]]
        for r in rules:
            sh(
                "ip",
                "netns",
                "exec",
                self.ns(aid),
                "iptables",
                "-A",
                *r,
                "-m",
                "statistic",
                "--mode",
                "random",
                "--probability",
                str(p),
                "-j",
                "DROP",
            )
        try:
            result = self.mission()
            dropped = self.dropped(aid)
            return {"agent": aid, "loss": p, "dropped_packets": dropped, **result}
        finally:
            for r in rules:
                sh(
                    "ip",
                    "netns",
                    "exec",
                    self.ns(aid),
                    "iptables",
                    "-D",
                    *r,
                    "-m",
                    "statistic",
                    "--mode",
                    "random",
                    "--probability",
                    str(p),
                    "-j",
                    "DROP",
                )

    def dropped(self, aid: str) -> int:
        """Packets dropped so far by the statistic rules in ``aid``'s namespace."""
        res = subprocess.run(
            ["ip", "netns", "exec", self.ns(aid), "iptables", "-L", "-v", "-n", "-x"],
            check=True,
            capture_output=True,
            text=True,
            timeout=30,
        )
        return sum(
            int(line.split()[0])
            for line in res.stdout.splitlines()
            if "statistic" in line and line.split()[0].isdigit()
        )

    def cut(self, aid: str) -> dict[str, Any]:
        """Converge, take ``aid``'s link down (detected, its tasks reallocated), bring it up (rejoins)."""
        everyone = set(range(len(self.ids)))
        before = self.mission()
        k = self.ids.index(aid)
        t0 = time.monotonic()
        sh("ip", "-n", self.ns("sw"), "link", "set", f"p-{aid}", "down")
        down = self.wait(everyone - {k}, t0)
        had = set(before["assignment"].get(aid, []))
        taken = {t for a, path in down["assignment"].items() for t in path}
        t1 = time.monotonic()
        sh("ip", "-n", self.ns("sw"), "link", "set", f"p-{aid}", "up")
        up = self.wait(everyone, t1)
        return {
            "agent": aid,
            "before": before,
            "down": {**down, "had": sorted(had), "reallocated": sorted(had & taken)},
            "up": up,
        }

    def partition(self, router_ip: str) -> dict[str, Any]:
        """Converge; drop all traffic between router 1 and router 0 (each group converges alone,
        the other departed); heal (one agreement again)."""
        rules = [["INPUT", "-s", router_ip], ["OUTPUT", "-d", router_ip]]
        ns, everyone = self.ns("r1"), set(range(len(self.ids)))
        before = self.mission()
        t0 = time.monotonic()
        for r in rules:
            sh("ip", "netns", "exec", ns, "iptables", "-A", *r, "-j", "DROP")
        try:
            split = self.wait(set(range(len(self.ids) // 2)), t0)
        finally:
            for r in rules:
                sh("ip", "netns", "exec", ns, "iptables", "-D", *r, "-j", "DROP")
        t1 = time.monotonic()
        joined = self.wait(everyone, t1)
        digests = {st.digest for i, (st, _) in self.monitor.snapshot().statuses.items() if i in everyone}
        return {"before": before, "split": split, "healed": {**joined, "digests": len(digests)}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--agents", required=True)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--router-peer", required=True, help="router 0's address (partitioned from router 1)")
    ap.add_argument("--json", action="store_true")
    ns = ap.parse_args(argv)
    say = (lambda *_: None) if ns.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    t = ZenohTransport.open(ZenohOptions(connect=(ns.endpoint,), no_multicast_scouting=True))
    out: dict[str, Any] = {}
    try:
        demo = Demo(t, ns.swarm, ns.agents.split(","), ns.prefix, say)
        out["startup_s"] = round(demo.wait_alive(), 3)
        say(f"all {len(demo.ids)} agents alive after {out['startup_s']} s")
        steps = [
            ("mission", demo.mission),
            ("loss", lambda: demo.loss("a1", 0.2)),
            ("cut", lambda: demo.cut("a2")),
            ("partition", lambda: demo.partition(ns.router_peer)),
        ]
        for name, step in steps:
            out[name] = step()
            say(f"{name}: {json.dumps(out[name])}")
    finally:
        t.close()
    if ns.json:
        print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
