"""The agent processes of a swarm run: forked by the launcher (default) or one interpreter each.

With the launcher (:mod:`.launcher`) the orchestrator starts one warm process that forks each
agent; without it (``AICBBA_NO_LAUNCHER=1``, or where ``fork`` is missing) each agent is
``python -m aicbba_daemon.daemon.entry --id ID ...``. Either way every agent is its own process
with its own pid, Zenoh session and liveliness token, dies with the orchestrator
(``--exit-with-parent``), and is reaped: :class:`AgentProcesses` hands out handles with
``pid``, ``poll``, ``wait``, ``send_signal`` and ``kill`` for both kinds. The fault campaign
may connect some agents to another router (``via``) and run some by another module (``wrap``:
its own interpreter, never forked by the launcher).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from ..transport.keys import check_chunk
from ..transport.zenoh_transport import ZenohOptions

ROOT = Path(__file__).resolve().parents[2]


def child_env() -> dict[str, str]:
    """The environment of a process this package starts: ours, with the checkout first on
    ``PYTHONPATH`` (so that ``python -m aicbba_daemon...`` runs this code)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


NO_LAUNCHER_ENV = "AICBBA_NO_LAUNCHER"


class Proc(Protocol):
    """What the orchestrator needs of an agent process (a subset of ``subprocess.Popen``)."""

    pid: int

    def poll(self) -> int | None: ...
    def wait(self, timeout: float | None = None) -> int: ...
    def send_signal(self, sig: int) -> None: ...
    def kill(self) -> None: ...


class Forked:
    """An agent forked by the launcher; the launcher reaps it and reports its exit code."""

    def __init__(self, pid: int) -> None:
        self.pid, self.exited = pid, threading.Event()
        self.code: int | None = None

    def poll(self) -> int | None:
        return self.code

    def wait(self, timeout: float | None = None) -> int:
        if not self.exited.wait(timeout):
            raise subprocess.TimeoutExpired(f"agent {self.pid}", timeout or 0)
        assert self.code is not None
        return self.code

    def send_signal(self, sig: int) -> None:
        if self.code is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # exited, not yet reported
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class Launcher:
    """The warm launcher process and the reader of its reports."""

    def __init__(self, env: dict[str, str], swarm: str) -> None:
        cmd = [
            sys.executable,
            "-m",
            "aicbba_daemon.daemon.launcher",
            "--exit-with-parent",
            str(os.getpid()),
            "--swarm",
            swarm,
        ]
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=None,
            env=env,
            cwd=str(ROOT),
            text=True,
            bufsize=1,
        )
        self.children: dict[int, Forked] = {}
        self.started: list[int] = []
        self.cond = threading.Condition()
        self.reader: threading.Thread | None = None

    def _ready(self) -> None:
        """Wait for the launcher's imports (they overlap the router's start-up), then read on."""
        if self.reader is not None:
            return
        ready = self._line()
        if ready is None or "ready" not in ready:
            raise RuntimeError("startup: the agent launcher did not start")
        self.reader = threading.Thread(target=self._read, name="launcher-reader", daemon=True)
        self.reader.start()

    def _line(self) -> dict[str, Any] | None:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else None

    def _read(self) -> None:
        while (msg := self._line()) is not None:
            with self.cond:
                if "started" in msg:
                    self.started.append(msg["started"])
                    self.children[msg["started"]] = Forked(msg["started"])
                elif "exited" in msg:
                    child = self.children.setdefault(msg["exited"], Forked(msg["exited"]))
                    child.code = msg["code"]
                    child.exited.set()
                self.cond.notify_all()
        with self.cond:  # the launcher is gone: so are its children (parent-death signal)
            for child in self.children.values():
                if child.code is None:
                    child.code = -int(signal.SIGKILL)
                    child.exited.set()
            self.cond.notify_all()

    def fork(self, argv: list[str], log: str | None, timeout_s: float = 30.0) -> Forked:
        """Ask for one agent; its handle once the launcher forked it."""
        assert self.proc.stdin is not None
        self._ready()
        with self.cond:
            n = len(self.started)
            self.proc.stdin.write(json.dumps({"argv": argv, "log": log}) + "\n")
            self.proc.stdin.flush()
            if not self.cond.wait_for(lambda: len(self.started) > n, timeout_s):
                raise RuntimeError("startup: the agent launcher stopped answering")
            return self.children[self.started[n]]

    def close(self) -> None:
        """End its input (it waits for its children, which the caller stopped) and reap it."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait(timeout=10)


class AgentProcesses:
    """The agent processes of one run; every one of them reaped by :meth:`stop_all`."""

    def __init__(
        self,
        endpoint: str,
        swarm: str,
        *,
        verbose: bool = False,
        zenoh: ZenohOptions | None = None,
        launcher: bool | None = None,
        via: Mapping[str, str] | None = None,
        wrap: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        self.endpoint, self.swarm, self.verbose, self.zenoh = endpoint, swarm, verbose, zenoh
        self.via = dict(via or {})  # agent -> the router endpoint it connects to instead of ``endpoint``
        self.wrap = {
            a: list(w) for a, w in (wrap or {}).items()
        }  # agent -> ``-m MODULE ARGS... --`` instead of the entry
        self.procs: dict[str, Proc] = {}
        self.extra: dict[str, list[str]] = {}  # agent -> more flags (a newcomer's description)
        self.logdir = tempfile.TemporaryDirectory(prefix="aicbba-swarm-")
        self.env = child_env()
        use = launcher if launcher is not None else (hasattr(os, "fork") and not os.environ.get(NO_LAUNCHER_ENV))
        self.launcher = Launcher(self.env, swarm) if use else None

    def flags(self, aid: str) -> list[str]:
        """The agent's flags (``aicbba agent``'s): its id, the swarm, zenoh's flags."""
        cmd = ["--id", aid, "--swarm", self.swarm]
        z = self.zenoh
        if z is None:
            cmd += ["-m", "client", "-e", self.via.get(aid, self.endpoint), "--no-multicast-scouting"]
        else:  # the orchestrator's mode and endpoints (never its -c/--cfg: that is its identity)
            cmd += [
                "-m",
                z.mode or "client",
                *[a for e in z.connect for a in ("-e", e)],
                *(["--no-multicast-scouting"] if z.no_multicast_scouting else []),
            ]
        return cmd + (["--verbose"] if self.verbose else []) + self.extra.get(aid, [])

    def command(self, aid: str) -> list[str]:
        """The command line of an agent without the launcher (or of a wrapped one, which the
        launcher never forks: ``python -m MODULE ARGS... -- FLAGS``); it exits when this process dies."""
        entry = [*self.wrap[aid], "--"] if aid in self.wrap else ["aicbba_daemon.daemon.entry"]
        return [
            sys.executable,
            "-m",
            *entry,
            *self.flags(aid),
            "--exit-with-parent",
            str(os.getpid()),
        ]

    def spawn(self, aid: str) -> Proc:
        """Start (or restart) agent ``aid``; its stderr goes to a log file (or ours when verbose)."""
        check_chunk(aid, "agents.id")
        log = None if self.verbose else str(Path(self.logdir.name) / f"{aid}.log")
        if self.launcher is not None and aid not in self.wrap:
            proc: Proc = self.launcher.fork(self.flags(aid), log)
        else:
            err = None if log is None else open(log, "ab")
            try:
                proc = subprocess.Popen(
                    self.command(aid),
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                    env=self.env,
                    cwd=str(ROOT),
                )
            finally:
                if err is not None:
                    err.close()
        self.procs[aid] = proc
        return proc

    def kill(self, aid: str) -> None:
        """SIGKILL agent ``aid`` and reap it."""
        proc = self.procs.get(aid)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)

    def signal(self, aid: str, sig: int) -> None:
        """Send ``sig`` to agent ``aid`` if it runs."""
        proc = self.procs.get(aid)
        if proc is not None and proc.poll() is None:
            proc.send_signal(sig)

    def log_tail(self, aid: str, lines: int = 3) -> str:
        path = Path(self.logdir.name) / f"{aid}.log"
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:]) if path.exists() else ""

    def stop_all(self, grace_s: float = 5.0) -> None:
        """SIGTERM every process (SIGCONT first: a stopped one could not act on it), wait up to
        ``grace_s``, SIGKILL the rest; reap them all, then the launcher."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if self.launcher is not None:
            self.launcher.close()
        self.logdir.cleanup()
