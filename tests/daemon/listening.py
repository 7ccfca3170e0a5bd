"""Routers on free loopback ports for tests, without the race of a port picked then bound.

Another process may take a port between ``free_port()`` and the router's bind: the router then
fails (a process exits, an in-process open raises), and it is tried again on another port.
Imported as ``from listening import ...`` (tests/daemon is on sys.path: pytest prepends it).
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from aicbba_daemon.daemon.router import free_port

T = TypeVar("T")
ATTEMPTS = 5


def router_process(
    cmd: Callable[[str], list[str]], log: Path, timeout_s: float = 60.0, **popen
) -> tuple[subprocess.Popen, str]:
    """``cmd(endpoint)`` started with its stderr in ``log``, once its log says it listens; and the endpoint."""
    for _ in range(ATTEMPTS):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        with open(log, "wb") as err:
            proc = subprocess.Popen(cmd(endpoint), stdin=subprocess.DEVNULL, stderr=err, **popen)
        deadline = time.monotonic() + timeout_s
        while proc.poll() is None:
            if " listening on " in log.read_text(errors="replace"):
                return proc, endpoint
            if time.monotonic() > deadline:
                proc.kill()
                proc.wait(10)
                raise AssertionError(f"the router did not listen within {timeout_s} s: {log.read_text()}")
            time.sleep(0.02)
    raise AssertionError(f"the router exited {ATTEMPTS} times: {log.read_text()}")


def on_free_port(open_: Callable[[str], T]) -> tuple[T, str]:
    """``open_(endpoint)`` (an in-process router) on a free loopback port; and the endpoint."""
    for attempt in range(ATTEMPTS):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            return open_(endpoint), endpoint
        except ConnectionError:
            if attempt == ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")
