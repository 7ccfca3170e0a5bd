"""A Zenoh router as a Python session in router mode (no ``zenohd`` ships from the registries here).

``aicbba router`` serves swarms across hosts; ``swarm run`` embeds one on a free loopback port.
"""

from __future__ import annotations

import json
import logging
import socket
import threading

from ..transport.zenoh_transport import ZenohOptions, ZenohTransport, build_config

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
    import signal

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
