"""An agent's heartbeat, sent apart from its work (docs/protocol.md, "beat").

The daemon's loop builds the beat (mission, index, digest, status revision, own stamp) whenever
one of them changes; the beacon puts the latest one every ``interval`` seconds on its own thread,
so an agent busy with a long step or a backlog of bids still beats on time (a starved swarm
must not release its busy members as silent). Without the thread (tests that drive
:meth:`AgentDaemon.tick` on a fake clock) the loop calls :meth:`Beacon.due` and sends inline.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from ..transport.beats import Beat, encode_beat


class Beacon:
    """Puts the latest beat payload with ``put`` every ``interval`` seconds on ``clock``."""

    def __init__(self, put: Callable[[bytes], None], clock: Callable[[], float]) -> None:
        self.put, self.clock = put, clock
        self.payload: bytes | None = None
        self.interval = math.inf
        self.last_sent = -math.inf
        self.sent = 0
        self.bytes = 0
        self.gap_max = 0.0  # the longest time between two beats sent (s): how starved the agent was
        self.thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._said: tuple | None = None  # what the current beat says (digest, revision, stamp, want)

    def set(self, payload: bytes | None, interval: float) -> None:
        """The beat to send from now on (None: stop beating, e.g. no mission)."""
        wake = interval < self.interval
        self.payload, self.interval = payload, interval
        if wake:
            self._wake.set()

    def offer(self, beat: Beat, interval: float) -> None:
        """The loop's current beat: encoded and set when what it says changed, and sent at once
        when it asks for a full state it did not ask for yet (docs/protocol.md, "beat"); then
        sent inline when due and no thread runs."""
        key = (beat.digest, beat.rev, beat.stamp, beat.want)
        if key != self._said:
            asks = set(beat.want) - set(self._said[3] if self._said else ())
            self._said = key
            self.set(encode_beat(beat), interval)
            if asks:
                self.send()
        self.due()

    def reset(self) -> None:
        """A new mission: no beat until one is set, and the counts start again. The interval
        stays, so the thread is not woken (a wake costs a switch of threads on a busy core): the
        mission's first beat is sent inline (:meth:`send`), and the thread beats on from it."""
        self._said = None
        self.payload = None
        self.sent = self.bytes = 0
        self.gap_max = 0.0

    def send(self) -> None:
        """Put the current beat now (nothing when there is none)."""
        payload = self.payload
        if payload is None:
            return
        self.put(payload)
        now = self.clock()
        if self.sent:
            self.gap_max = max(self.gap_max, now - self.last_sent)
        self.sent += 1
        self.bytes += len(payload)
        self.last_sent = now

    def due(self) -> None:
        """The inline path: send when the interval ran out (only without the thread)."""
        if self.thread is None and self.clock() >= self.last_sent + self.interval:
            self.send()

    def start(self) -> None:
        """Beat on a daemon thread until :meth:`stop`."""
        self.thread = threading.Thread(target=self._run, name="aicbba-beacon", daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self.thread is not None:
            self.thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = self.last_sent + self.interval - self.clock()
            if wait > 0 or self.payload is None:  # nothing to send: look again an interval on
                self._wake.wait(min(wait if wait > 0 else self.interval, 1.0))
                self._wake.clear()
                continue
            try:
                self.send()
            except Exception:  # a closed session at shutdown: stop beating
                if self._stop.is_set():
                    return
                self.last_sent = self.clock()
