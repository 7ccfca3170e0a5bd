"""Resident memory of hand-started agent daemons over TLS and TCP: idle, through the largest mission, after.

    python benchmarks/bench_memory.py                  # TLS and TCP, 6 agents x 700 tasks, 3 missions, the flood
    python benchmarks/bench_memory.py --quick          # one mission per transport, no flood
    python benchmarks/bench_memory.py --json
    python benchmarks/bench_memory.py --agent-cfg KEY:VALUE   # try a zenoh setting on the agents
    python benchmarks/bench_memory.py --router-cfg KEY:VALUE  # ... on the router

Each case starts, as an operator would, a router (``aicbba router``), ``--agents`` agent daemons
(``aicbba agent``) and, for each mission, an orchestrator (``aicbba swarm run --no-spawn``), all
on a free loopback port: over TLS with the files of ``aicbba deploy init`` (mutual TLS and access
control), over TCP with plain endpoints. Every agent's VmRSS is sampled every 50 ms:

- ``idle``: after every agent is connected and has been idle for 2 s;
- ``peak``: the largest VmRSS during the missions (and VmHWM at the end);
- ``after``: 3 s after each mission ended (and, by kind of mapping, what the first agent holds);
- ``junk_flood`` / ``oversize_flood``: 250 KiB / 32 MiB payloads of noise put on the mission and
  ``bid/a0`` keys for 3 s (over TLS by the identities the access control lets put there: the
  orchestrator's and a0's): the peak during it and VmRSS 3 s later.

Targets: peak <= 100 MB and after - idle <= 10 MB for every agent, over TLS and TCP alike.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aicbba_daemon.core.generate import generate  # noqa: E402

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
CLI = [sys.executable, "-m", "cli.main"]

FLOODER = r"""
import os, sys, time
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, open_session
endpoint, config, keys, seconds, size = sys.argv[1:6]
keys, seconds, size = keys.split(","), float(seconds), int(size)
opts = ZenohOptions(config=config) if config else ZenohOptions(connect=(endpoint,), no_multicast_scouting=True)
session = open_session(opts)
pubs = [session.declare_publisher(k) for k in keys]
noise = [os.urandom(size) for _ in range(4)]
t0, sent = time.monotonic(), 0
while time.monotonic() - t0 < seconds:
    for pub in pubs:
        pub.put(noise[sent % 4])
        sent += 1
print(sent, flush=True)
session.close()
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def vm_kb(pid: int, field: str = "VmRSS") -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field))


class Sampler(threading.Thread):
    """Samples each pid's VmRSS every 50 ms while running; ``peak`` per pid (kB)."""

    def __init__(self, pids: list[int]) -> None:
        super().__init__(daemon=True)
        self.pids, self.peak, self.halt = pids, dict.fromkeys(pids, 0), threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.05):
            for pid in self.pids:
                try:
                    self.peak[pid] = max(self.peak[pid], vm_kb(pid))
                except (OSError, StopIteration):
                    pass

    def stop(self) -> dict[int, int]:
        self.halt.set()
        self.join(5)
        return self.peak


def where_kb(pid: int) -> dict[str, int]:
    """Resident kB of ``pid`` by kind of mapping: the brk heap, anonymous mappings (malloc arenas of
    other threads, mmapped buffers), and files (libraries)."""
    out = {"heap": 0, "anon": 0, "file": 0}
    files: dict[str, int] = {}
    kind, name = "anon", ""
    with open(f"/proc/{pid}/smaps") as f:
        for line in f:
            parts = line.split()
            if "-" in parts[0] and len(parts) >= 5:
                name = parts[5] if len(parts) > 5 else ""
                kind = "heap" if name == "[heap]" else "file" if name.startswith("/") else "anon"
            elif parts[0] == "Rss:":
                out[kind] += int(parts[1])
                if kind == "file":
                    files[name] = files.get(name, 0) + int(parts[1])
    top = sorted(files.items(), key=lambda kv: -kv[1])[:3]
    return {**out, "top_files": [f"{os.path.basename(k)}:{v // 1024}" for k, v in top]}


def rss(pids: list[int]) -> list[int]:
    return [vm_kb(p) for p in pids]


def settle(pids: list[int], seconds: float) -> list[int]:
    """VmRSS of each pid after ``seconds`` (the agents trim their heap every second)."""
    time.sleep(seconds)
    return rss(pids)


def start(cmd: list[str], procs: list[subprocess.Popen], env: dict[str, str] | None = None) -> subprocess.Popen:
    p = subprocess.Popen(cmd, cwd=ROOT, env={**ENV, **(env or {})}, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    procs.append(p)
    return p


def connected(pid: int, port: int) -> bool:
    """Whether process ``pid`` holds an established TCP connection to 127.0.0.1:``port``."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    with open(f"/proc/{pid}/net/tcp") as f:
        rows = [line.split() for line in f.readlines()[1:]]
    return any(r[2] == f"0100007F:{port:04X}" and r[3] == "01" and r[9] in inodes for r in rows)


def wait_connected(pids: list[int], port: int, timeout: float = 60.0) -> None:
    """Until every agent holds an established connection to the router's port."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if all(connected(p, port) for p in pids):
            return
        time.sleep(0.1)
    raise RuntimeError(f"agents not connected within {timeout} s")


def flood_case(endpoint: str, swarm: str, conn: dict, transport: str, pids: list[int], size: int) -> dict:
    """Noise payloads of ``size`` bytes on the mission and bid keys for 3 s (over TLS, as the ACL
    lets them in: the orchestrator's identity on ``mission``, a0's on ``bid/a0``): every agent's
    peak during it and its VmRSS 3 s later (MB)."""
    p = f"aicbba/{swarm}"
    if transport == "tls":
        jobs = [(conn["orchestrator"][1], f"{p}/mission"), (conn["a0"][1], f"{p}/bid/a0")]
    else:
        jobs = [("", f"{p}/mission,{p}/bid/a0")]
    sampler = Sampler(pids)
    sampler.start()
    flooders = [
        subprocess.Popen(
            [sys.executable, "-c", FLOODER, endpoint, cfg, keys, "3", str(size)],
            cwd=ROOT,
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )  # fmt: skip
        for cfg, keys in jobs
    ]
    sent = 0
    for f in flooders:
        out, err = f.communicate(timeout=60)
        if f.returncode != 0:
            raise RuntimeError(f"flooder failed: {err.strip()}")
        sent += int(out)
    peak = sampler.stop()
    after = settle(pids, 3.0)
    return {
        "puts": sent,
        "peak_mb": [round(peak[p] / 1024, 1) for p in pids],
        "after_mb": [round(k / 1024, 1) for k in after],
    }


def run_case(
    transport: str,
    n: int,
    m: int,
    missions: int,
    flood: bool,
    agent_cfg: list[str],
    agent_env: dict[str, str],
    router_cfg: list[str],
    tmp: Path,
) -> dict:
    port, swarm = free_port(), f"mem-{secrets.token_hex(3)}"
    ids = [f"a{i}" for i in range(n)]
    endpoint = f"{transport}/127.0.0.1:{port}"
    out = tmp / transport
    if transport == "tls":
        subprocess.run(
            [*CLI, "deploy", "init", "--agents", ",".join(ids), "--endpoint", endpoint, "--out", str(out),
             "--swarm", swarm],
            cwd=ROOT, env=ENV, check=True, stdout=subprocess.DEVNULL,
        )  # fmt: skip
        router_cmd = [*CLI, "router", "-c", str(out / "router.json5")]
        conn = {aid: ["-c", str(out / f"{aid}.json5")] for aid in [*ids, "orchestrator"]}
    else:
        out.mkdir(parents=True, exist_ok=True)
        router_cmd = [*CLI, "router", "-l", endpoint, "--no-multicast-scouting"]
        conn = {aid: ["-e", endpoint, "--no-multicast-scouting"] for aid in [*ids, "orchestrator"]}
    extra = [a for kv in agent_cfg for a in ("--cfg", kv)]
    procs: list[subprocess.Popen] = []
    scn_file = out / "scenario.json"
    try:
        start([*router_cmd, *(a for kv in router_cfg for a in ("--cfg", kv))], procs)
        agents = [start([*CLI, "agent", "--id", a, "--swarm", swarm, *conn[a], *extra], procs, agent_env) for a in ids]
        pids = [p.pid for p in agents]
        wait_connected(pids, port)
        idle = settle(pids, 2.0)
        idle_kinds = [where_kb(p) for p in pids]
        sampler = Sampler(pids)
        sampler.start()
        after, seconds, codes = [], [], []
        for k in range(missions):
            scn_file.write_text(json.dumps(generate("uniform", n, m, seed=k).to_json()))
            t0 = time.monotonic()
            res = subprocess.run(
                [*CLI, "swarm", "run", str(scn_file), "--no-spawn", "--swarm", swarm, "-H", "H2", "--json",
                 "--timeout", "120", *conn["orchestrator"]],
                cwd=ROOT, env=ENV, capture_output=True, timeout=300,
            )  # fmt: skip
            seconds.append(round(time.monotonic() - t0, 1))
            codes.append(res.returncode)
            after.append(settle(pids, 3.0))
        peak = sampler.stop()
        hwm = [vm_kb(p, "VmHWM") for p in pids]
        kinds = [where_kb(p) for p in pids]
        row: dict = {
            "transport": transport,
            "agents": n,
            "tasks": m,
            "mission_s": seconds,
            "exit_codes": codes,
            "idle_mb": [round(k / 1024, 1) for k in idle],
            "peak_mb": [round(peak[p] / 1024, 1) for p in pids],
            "hwm_mb": [round(k / 1024, 1) for k in hwm],
            "after_mb": [[round(k / 1024, 1) for k in a] for a in after],
            "idle_by_kind_mb": {k: [round(w[k] / 1024, 1) for w in idle_kinds] for k in ("heap", "anon", "file")},
            "after_by_kind_mb": {k: [round(w[k] / 1024, 1) for w in kinds] for k in ("heap", "anon", "file")},
            "after_top_files_mb": kinds[0]["top_files"],
        }
        if flood:
            for label, size in (("junk", 250 * 1024), ("oversize", 32 * 1024 * 1024)):
                row[f"{label}_flood"] = flood_case(endpoint, swarm, conn, transport, pids, size)
        return row
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one mission per transport, no flood")
    ap.add_argument("--missions", type=int, default=3, help="missions per transport")
    ap.add_argument("--no-flood", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--agents", type=int, default=6)
    ap.add_argument("--tasks", type=int, default=700)
    ap.add_argument("--transport", choices=("tls", "tcp"), action="append")
    ap.add_argument("--agent-cfg", action="append", default=[], help="zenoh KEY:VALUE for the agents")
    ap.add_argument("--router-cfg", action="append", default=[], help="zenoh KEY:VALUE for the router")
    ap.add_argument("--agent-env", action="append", default=[], help="NAME=VALUE in the agents' environment")
    args = ap.parse_args()
    missions = 1 if args.quick else args.missions
    env = dict(kv.split("=", 1) for kv in args.agent_env)
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        rows = [
            run_case(
                t,
                args.agents,
                args.tasks,
                missions,
                not (args.quick or args.no_flood),
                args.agent_cfg,
                env,
                args.router_cfg,
                Path(tmp),
            )
            for t in args.transport or ("tls", "tcp")
        ]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
