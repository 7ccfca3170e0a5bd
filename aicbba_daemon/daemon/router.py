"""A Zenoh router as a Python session in router mode (no ``zenohd`` ships from the registries here).

``aicbba router`` serves swarms across hosts; ``swarm run`` starts one as a process of its own on
a free loopback port (:func:`start_router_process`), so that no Python of the orchestrator runs
in the process that routes the swarm's traffic; :func:`loopback_router` opens one in this
process (tests and the fault campaign's upstream router).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

from ..transport.zenoh_transport import ZenohOptions, ZenohTransport, build_config
from .procs import child_env

log = logging.getLogger("aicbba.router")
DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free right now on ``host`` (bind to port 0 and read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


#: Free ports tried by :func:`loopback_router` before it gives up.
LOOPBACK_ATTEMPTS = 8


def loopback_router(port: int | None = None) -> tuple[ZenohTransport, str]:
    """A router on ``tcp/127.0.0.1:PORT``, multicast off; and its endpoint.

    Without ``port``, a free one: another process may take the port between :func:`free_port`
    and the router's bind, so a failed bind is retried on a new port.
    """
    for attempt in range(1 if port else LOOPBACK_ATTEMPTS):
        endpoint = f"tcp/127.0.0.1:{port or free_port()}"
        opts = ZenohOptions(mode="router", listen=(endpoint,), no_multicast_scouting=True)
        try:
            return ZenohTransport.open(opts, default_mode="router"), endpoint
        except ConnectionError:
            if port or attempt == LOOPBACK_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


#: How long a router process may take to listen.
ROUTER_START_S = 30.0


def start_router_process(
    swarm: str, connect: Sequence[str] = (), timeout_s: float = ROUTER_START_S, listen: str | None = None
) -> tuple[subprocess.Popen[str], str]:
    """A router process (``python -m aicbba_daemon.daemon.router``, multicast off) listening on a
    free loopback port (a port taken meanwhile is retried) or on ``listen`` (a router started
    again where its clients look for it), connected to ``connect``, labelled ``--swarm swarm``
    and ending with this process; the process and its endpoint, once it says it listens. Stop it
    with :func:`stop_process`."""
    env = child_env()
    for _ in range(LOOPBACK_ATTEMPTS):
        endpoint = listen or f"tcp/127.0.0.1:{free_port()}"
        cmd = [sys.executable, "-m", "aicbba_daemon.daemon.router", "-l", endpoint]
        cmd += [a for e in connect for a in ("-e", e)]
        cmd += ["--swarm", swarm, "--exit-with-parent", str(os.getpid())]
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env
        )
        timer = threading.Timer(timeout_s, proc.kill)  # a router that never answers cannot block the read
        timer.start()
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
        finally:
            timer.cancel()
        if line.startswith("listening "):
            return proc, endpoint
        stop_process(proc)
        if listen:  # the port of a router just killed may take a moment to be free again
            time.sleep(0.2)
    raise ConnectionError(f"router: did not start on {LOOPBACK_ATTEMPTS} loopback ports")


def stop_process(proc: subprocess.Popen[str]) -> None:
    """End ``proc`` (SIGTERM, SIGKILL after 5 s) and reap it."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)
    if proc.stdout is not None:
        proc.stdout.close()


def router_options(opts: ZenohOptions) -> ZenohOptions:
    """``opts`` for a router: mode router unless the config file or ``-m`` says otherwise; a listen
    endpoint (``tcp/0.0.0.0:7447``, zenoh's port) when none is given by flag or file."""
    listen = opts.listen or (() if opts.config else (DEFAULT_LISTEN,))
    return ZenohOptions(
        mode=opts.mode,
        connect=opts.connect,
        listen=listen,
        config=opts.config,
        no_multicast_scouting=opts.no_multicast_scouting,
        cfg=opts.cfg,
    )


def serve_router(opts: ZenohOptions, stop: threading.Event, ready: threading.Event | None = None) -> None:
    """Open a router with ``opts`` and keep it up until ``stop`` is set; then close it."""
    ropts = router_options(opts)
    transport = ZenohTransport.open(ropts, default_mode="router")
    try:
        listen = ropts.listen or json.loads(build_config(ropts, "router").get_json("listen/endpoints") or "[]")
        if isinstance(listen, dict):  # zenoh's per-mode default
            listen = listen.get("router", [])
        log.info("router %s listening on %s", transport.session.zid(), ", ".join(map(str, listen)) or "zenoh's default")
        if ready is not None:
            ready.set()
        while not stop.wait(0.2):
            pass
    finally:
        transport.close()


def main(argv: list[str] | None = None) -> int:
    """A loopback relay for tests and the fault campaign: ``python -m aicbba_daemon.daemon.router
    -l tcp/127.0.0.1:P [-e ENDPOINT ...] [--exit-with-parent PID] [--swarm LABEL]`` (multicast off). It prints one
    line, ``listening ENDPOINT``, once the router is open, and runs until SIGTERM or SIGINT.
    ``aicbba router`` is the command for deployments."""
    import argparse

    p = argparse.ArgumentParser(prog="aicbba-relay-router")
    p.add_argument("-l", "--listen", required=True)
    p.add_argument("-e", "--connect", action="append", default=[])
    p.add_argument("--exit-with-parent", type=int, metavar="PID")
    p.add_argument("--swarm", default="", help="label only: the swarm this relay serves")
    ns = p.parse_args(argv)
    if ns.exit_with_parent is not None:
        from .entry import exit_with_parent

        exit_with_parent(ns.exit_with_parent)
    stop, ready = threading.Event(), threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    opts = ZenohOptions(mode="router", listen=(ns.listen,), connect=tuple(ns.connect), no_multicast_scouting=True)
    server = threading.Thread(target=serve_router, args=(opts, stop, ready), daemon=True)
    server.start()
    while not ready.wait(0.05):
        if not server.is_alive():  # the open failed (its error is on stderr)
            return 1
    print(f"listening {ns.listen}", flush=True)
    server.join()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
