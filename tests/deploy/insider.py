"""An insider holding one agent's certificate: it re-puts that agent's real bids, well-formed,
with other agents' stamps forged (issue 17's stamp poisoning), on the agent's own key.

:class:`Insider` runs on a session of its own with the insider's identity; :func:`forge` is the
forgery of one variant, applied to the clock vector of a real bid.
"""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np

from aicbba_daemon.core.stamps import MAX_STAMP
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.zenoh_transport import ZenohTransport

VARIANTS = ("one_max", "all_max", "one_under_max", "all_under_max", "ramp")


def forge(variant: str, s: np.ndarray, me: int, victims: list[int], elapsed_s: float) -> np.ndarray:
    """The forged clock vector: victims' stamps at the wire maximum, one under it, or a ramp that
    starts plausible (200 ms ahead) and gains 2 s a second on the victims' real clocks; the
    insider's own stamp one past the real bid's."""
    out = s.copy()
    out[me] += 1  # newer than the real bid it copies, so receivers do not skip it as stale
    targets = victims[:1] if variant.startswith("one") else victims
    if variant.endswith("under_max"):
        out[targets] = MAX_STAMP - 1
    elif variant.endswith("max"):
        out[targets] = MAX_STAMP
    else:
        out[targets] = s[targets] + int(200 + 2000 * elapsed_s)
    return out


class Insider:
    """Re-puts every real bid of agent ``aid`` (index ``me``) with forged stamps, ``count`` times."""

    def __init__(
        self, transport: ZenohTransport, swarm: str, aid: str, me: int, victims: list[int], variant: str, count: int
    ) -> None:
        self.t, self.keys, self.aid = transport, SwarmKeys(swarm), aid
        self.me, self.victims, self.variant, self.left = me, victims, variant, count
        self.sent = 0
        self.forged: set[bytes] = set()
        self.lock = threading.Lock()
        self.t0 = time.monotonic()
        transport.subscribe(self.keys.bid(aid), self._on_bid)

    def _on_bid(self, key: str, payload: bytes) -> None:
        with self.lock:
            if self.left <= 0 or payload in self.forged:  # our own put, heard back
                return
            self.left -= 1
        obj = msgpack.unpackb(payload)
        s = np.frombuffer(obj["s"], dtype="<i8")
        forged = forge(self.variant, s, self.me, self.victims, time.monotonic() - self.t0)
        obj["s"] = forged.astype("<i8").tobytes()
        data = msgpack.packb(obj)
        with self.lock:
            self.forged.add(data)
            self.sent += 1
        self.t.put(key, data)
