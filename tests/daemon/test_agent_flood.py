"""Agent processes under a flood on a real Zenoh router (loopback, multicast off, bounded, reaped).

A flooder process puts random 200-byte payloads and well-formed forged bids on ``bid/a1`` as fast
as it can while a stranger announces a mission with ``period_ms=0.001``, then floods the mission
key; the agents' resident memory stays under 80 MB, their counters attribute the flood to its
key, and the next clean mission converges with every agent and no invalid message. The figures (flood rate, what the
agents received, peak RSS) are recorded as test properties.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
from hand_agents import growth_within, rss_kb, settled_kb, start_agent, stop_agents  # tests/daemon is on sys.path

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.router import loopback_router
from aicbba_daemon.transport.beats import encode_ask
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.wire import Mission, MissionMismatch, WireError, decode_status, encode_mission
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[2]
#: How far above its baseline (its VmRSS once the first mission converged) an agent may go during
#: the floods, and what it may keep after them. Measured: 9-33 MB peak (samples zenoh queues for
#: the agent's callbacks: docs/daemon.md, "Memory"), about 1 MB kept. An agent that kept each
#: flooded 200-byte bid payload (tens of thousands received) keeps 10-20 MB and fails.
PEAK_GROWTH_KB = 48 * 1024
GROWTH_KB = 4 * 1024
FLOOD_S = 4.0

FLOODER = r"""
import os, sys, time
import numpy as np, msgpack, zenoh
endpoint, key, mission, n, m, seconds, mode = sys.argv[1:8]
n, m, seconds = int(n), int(m), float(seconds)
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["%s"]' % endpoint)
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("transport/shared_memory/enabled", "false")
session = zenoh.open(conf)
pub = session.declare_publisher(key)
rng = np.random.default_rng(1)
if mode == "bid":  # random 200-byte payloads, and well-formed bids of the mission claiming agent 1
    junk = [rng.bytes(200) for _ in range(256)]
    stamp = int(time.time() * 1000)
    forged = [msgpack.packb({"v": 1, "kind": "bid", "mission": mission, "sender": 1, "h": "H2",
                             "y": rng.uniform(1e6, 1e7, m).tobytes(), "z": np.ones(m, dtype="<i4").tobytes(),
                             "s": np.full(n, stamp + i, dtype="<i8").tobytes()}, use_bin_type=True) for i in range(256)]
    payloads = [forged[i] if i % 4 == 0 else junk[i] for i in range(256)]
else:  # missions: 1 MB of noise, 500 KB of nested empty lists, a well-formed 200 x 1000 mission
    from aicbba_daemon.core.generate import generate
    from aicbba_daemon.transport.wire import Mission, encode_mission
    payloads = [rng.bytes(1_000_000), msgpack.packb({"v": 1, "kind": "mission", "scenario": {"x": [[]] * 500_000}}),
                encode_mission(Mission(mission_id="evil-big",
                                       scenario=generate("uniform", 200, 1000, seed=1).to_json()))]
sent, t0 = 0, time.monotonic()
while time.monotonic() - t0 < seconds:
    for p in payloads:
        pub.put(p)
    sent += len(payloads)
print(sent, time.monotonic() - t0, flush=True)
pub.undeclare()
session.close()
"""


class Watcher:
    """The orchestrator's side, minimal: serve and put missions, keep each agent's latest status."""

    def __init__(self, endpoint: str, keys: SwarmKeys) -> None:
        self.keys = keys
        self.session = ZenohTransport.open(ZenohOptions(mode="client", connect=(endpoint,), no_multicast_scouting=True))
        self.lock = threading.Lock()
        self.latest: dict[str, object] = {}
        self.invalid_status: list[str] = []
        self.mission: Mission | None = None
        self.payload = b""
        self.scn = None
        self.session.serve(keys.mission, lambda: self.payload or None)
        self.session.subscribe(keys.status(), self._on_status)

    def _on_status(self, key: str, payload: bytes) -> None:
        with self.lock:
            if self.mission is None:
                return
            try:
                st = decode_status(
                    payload, mission=self.mission.mission_id, n_agents=self.scn.n_agents, n_tasks=self.scn.n_tasks
                )
            except MissionMismatch:  # a late status of the previous mission
                return
            except WireError as exc:
                self.invalid_status.append(str(exc))
                return
            self.latest[st.agent] = st

    def publish(self, scn, mission_id: str) -> None:
        with self.lock:
            self.scn = scn
            self.mission = Mission(
                mission_id=mission_id,
                scenario=scn.to_json(),
                algorithm="cbba",
                heuristic="H2",
                seed=0,
                fault={},
                settle_ms=100.0,
                period_ms=100.0,
                dead_ms=1500.0,
            )
            self.payload = encode_mission(self.mission)
            self.latest = {}
        self.session.put(self.keys.mission, self.payload)

    def converged(self) -> bool:
        with self.lock:
            sts = list(self.latest.values())
            n = self.scn.n_agents
        return (
            len(sts) == n
            and all(s.settled for s in sts)
            and len({s.digest for s in sts}) == 1
            and all(set(s.live) == set(range(n)) for s in sts)
        )

    def wait(self, timeout: float) -> bool:
        return self.until(lambda latest: self.converged(), timeout)

    def until(self, pred, timeout: float) -> bool:
        """Poll ``pred(latest statuses)`` every 50 ms until it holds (True) or ``timeout`` s pass,
        asking every agent for its status every half second (statuses are sent on change)."""
        deadline, next_ask = time.monotonic() + timeout, 0.0
        while time.monotonic() < deadline:
            with self.lock:
                latest, mission = dict(self.latest), self.mission
            if pred(latest):
                return True
            if mission is not None and time.monotonic() >= next_ask:
                self.session.put(self.keys.ask, encode_ask(mission.mission_id))
                next_ask = time.monotonic() + 0.5
            time.sleep(0.05)
        return False


def flood(procs: list, agent_pids: list[int], args: list[str], env: dict) -> tuple[float, float, list[int]]:
    """Run the flooder with ``args`` until it ends, sampling the agents' VmRSS every 20 ms: (puts per
    second, seconds, peak kB per agent)."""
    flooder = subprocess.Popen(
        [sys.executable, "-c", FLOODER, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True
    )
    procs.append(flooder)
    peak = [0] * len(agent_pids)
    while flooder.poll() is None:
        peak = [max(k, rss_kb(pid)) for k, pid in zip(peak, agent_pids)]
        time.sleep(0.02)
    out, _ = flooder.communicate(timeout=30)
    sent, secs = out.split()
    return int(sent) / float(secs), float(secs), peak


def test_flood_on_one_key_bounded_attributed_then_clean(record_property):
    """Flood bid/a1 for 4 s, then the mission key for 3 s: every agent stays within 48 MB above its
    baseline after the first convergence and settles back within 4 MB of it, a0
    and a2 count the flood on bid/a1 (rate_limited_bid, invalid_bid), a stranger's period_ms=0.001
    mission and the mission flood (noise, a container bomb, a 200 x 1000 mission over the agents'
    limit) are refused and counted; the following clean mission converges with all agents and no
    invalid messages."""
    scn = generate("uniform", 3, 9, seed=6)
    name = f"flood-{secrets.token_hex(4)}"
    keys = SwarmKeys(name)
    router, endpoint = loopback_router()
    procs: list[subprocess.Popen] = []
    watcher = None
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:
        watcher = Watcher(endpoint, keys)
        watcher.publish(scn, f"flooded-{secrets.token_hex(4)}")
        procs += [start_agent(aid, name, endpoint) for aid in scn.agent_ids]
        pids = [p.pid for p in procs]
        assert watcher.wait(60.0), "the swarm did not converge before the flood"
        base = settled_kb(pids)
        mid, sizes = watcher.mission.mission_id, [str(scn.n_agents), str(scn.n_tasks)]
        bad = {**msgpack.unpackb(encode_mission(watcher.mission), raw=False), "mission": "evil-1", "period_ms": 0.001}
        watcher.session.put(keys.mission, msgpack.packb(bad))
        rate, secs, peak = flood(procs, pids, [endpoint, keys.bid("a1"), mid, *sizes, str(FLOOD_S), "bid"], env)

        def counted(latest) -> bool:  # the counters of the bid flood have reached a0's and a2's statuses
            cs = [latest[a].counters if a in latest else {} for a in ("a0", "a2")]
            return all(c.get("rate_limited_bid/a1", 0) > 0 and c.get("invalid_bid/a1", 0) > 0 for c in cs)

        watcher.until(counted, 10.0)  # the assertions below say what was missing, if anything
        with watcher.lock:
            counters = {a: dict(watcher.latest[a].counters) for a in ("a0", "a2") if a in watcher.latest}
        flooded_converged = watcher.converged()
        m_rate, _, m_peak = flood(procs, pids, [endpoint, keys.mission, mid, *sizes, "3", "mission"], env)
        watcher.until(
            lambda latest: all(
                a in latest
                and latest[a].counters.get("invalid_mission/mission", 0)
                > counters.get(a, {}).get("invalid_mission/mission", 0)
                for a in ("a0", "a2")
            ),
            10.0,
        )
        with watcher.lock:
            after = {a: dict(st.counters) for a, st in watcher.latest.items()}
        hwm = [rss_kb(pid, "VmHWM") for pid in pids]
        growth = growth_within(pids, base, GROWTH_KB)
        peak_growth = [max(a, b) - k for a, b, k in zip(peak, m_peak, base)]
        received = {a: sum(v for k, v in c.items() if k.endswith("/a1")) for a, c in counters.items()}
        for key, value in (
            ("bid_flood_puts_per_s", round(rate)),
            ("bid_flood_received_by_a0", received.get("a0")),
            ("mission_flood_puts_per_s", round(m_rate)),
            ("baseline_kb", base),
            ("peak_growth_kb", peak_growth),
            ("growth_after_kb", growth),
            ("vm_hwm_kb", hwm),
            ("flooded_mission_converged", flooded_converged),
        ):
            record_property(key, value)
        print(
            f"\nbid flood {rate:.0f} puts/s for {secs:.1f} s; a0 counted {received.get('a0')} on bid/a1 "
            f"({counters.get('a0', {}).get('rate_limited_bid/a1')} rate-limited); converged after it: "
            f"{flooded_converged}; mission flood {m_rate:.0f} puts/s; baseline kB {base}, peak growth {peak_growth}, "
            f"growth after {growth}, HWM {hwm}"
        )
        assert max(peak_growth) <= PEAK_GROWTH_KB, (base, peak, m_peak)
        assert max(growth) <= GROWTH_KB, (base, growth)
        for a in ("a0", "a2"):
            c = counters[a]
            assert c.get("rate_limited_bid/a1", 0) > 0 and c.get("invalid_bid/a1", 0) > 0, c
            assert c.get("invalid_mission/mission", 0) >= 1, c
            assert after[a]["invalid_mission/mission"] > c["invalid_mission/mission"], after[a]

        watcher.publish(scn, f"clean-{secrets.token_hex(4)}")
        assert watcher.wait(60.0), "the clean mission after the floods did not converge"
        with watcher.lock:
            first = dict(watcher.latest)
        # one more status from every agent after the agreement: late invalid counts would show there
        assert watcher.until(lambda latest: all(latest[a] is not first[a] for a in first), 10.0)
        with watcher.lock:
            clean = {a: st.counters for a, st in watcher.latest.items()}
        assert set(clean) == set(scn.agent_ids)
        assert all(c.get("invalid", 0) == 0 for c in clean.values()), clean
        assert watcher.invalid_status == []
    finally:
        stop_agents(procs)
        if watcher is not None:
            watcher.session.close()
        router.close()
