"""Stamps are clocks: a bound on what a relayed stamp may claim (docs/protocol.md, "Stamp bound").

A bid carries its sender's clock vector ``s``: ``s[m]`` is the newest stamp of agent m's own
clock the sender has heard. Stamps of m are m's wall-clock milliseconds (or one more than its
last stamp), so a relayed ``s[m]`` cannot run ahead of what m itself can have said by now: the
newest stamp heard from m directly, plus the time since it was first heard, plus a margin for
latency and for bursts of steps. A claim past that is a lie of the sender's (the key it came on
authenticates the sender, not what it relays): the bid is refused whole and the sender blamed.

Two margins keep honest relays safe. A receiver adopts a relayed stamp only up to its *adopt*
bound (a claim between the two bounds is taken with its stamp clamped to the adopt bound), and
refuses only past the *refuse* bound, which lies further out by more than any latency
difference between two receivers; so what one honest receiver adopted and relays is never past
another's refuse bound. A stamp of an agent not yet heard directly is adopted only up to this
receiver's own clock plus the declared clock offsets (no margin: a forged lead must not land
before the agent is heard), and never refused.
Every stamp saturates at :data:`MAX_STAMP`, the wire's range, so no arithmetic leaves it.

Pure: the caller passes the clocks (monotonic seconds for when stamps were heard, and its own
stamp clock in ms); no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ADOPT_MARGIN_MS", "MAX_STAMP", "StampCheck", "StampGuard", "saturate"]

#: The largest stamp on the wire (``docs/protocol.md``): wall-clock ms, about 285 000 years.
MAX_STAMP = 2**53
#: How far (ms) a relayed stamp may run ahead of the bound's base before it is clamped.
ADOPT_MARGIN_MS = 3000


def saturate(stamp: int) -> int:
    """``stamp`` within the wire's range 0..:data:`MAX_STAMP`."""
    return min(max(int(stamp), 0), MAX_STAMP)


@dataclass(frozen=True)
class StampCheck:
    """What :meth:`StampGuard.check` found: ``culprit`` is the agent whose stamp the sender claimed
    past the refuse bound (None: the bid is accepted), ``s`` the clock vector to adopt (the
    bid's own array when nothing was clamped), ``clamped`` how many entries were clamped."""

    culprit: int | None
    claimed: int
    bound: int
    s: np.ndarray
    clamped: int = 0


class StampGuard:
    """The stamp bound of one receiver (agent ``me`` of ``n`` agents).

    ``margin_ms`` is the adopt margin (add the mission's injected latency and jitter); the refuse
    bound lies ``2 * margin_ms`` past the base. ``offset_ms`` bounds how far another agent's clock
    may run ahead of this agent's (the declared clock skews), for agents not heard directly yet.
    """

    def __init__(self, n: int, me: int, *, margin_ms: int = ADOPT_MARGIN_MS, offset_ms: int = 0) -> None:
        if not 0 <= me < n:
            raise ValueError(f"me: agent index {me} out of range 0..{n - 1}")
        if margin_ms <= 0 or offset_ms < 0:
            raise ValueError("margin_ms: must be positive (and offset_ms not negative)")
        self.n, self.me, self.margin_ms, self.offset_ms = n, me, int(margin_ms), int(offset_ms)
        self.heard = np.full(n, -1, dtype=np.int64)  # newest stamp heard from each agent itself; -1 none
        self.since = np.zeros(n, dtype=np.float64)  # when (s, the caller's clock) that stamp was first heard
        self.floor = np.zeros(n, dtype=np.int64)  # ``heard``, 0 for none: a stamp at most this is always adopted

    def hear(self, k: int, stamp: int, now_s: float) -> None:
        """Agent k itself said ``stamp`` (its own entry of a bid on its own key), heard at ``now_s``."""
        stamp = saturate(stamp)
        if stamp > self.heard[k]:
            self.heard[k], self.since[k], self.floor[k] = stamp, now_s, stamp

    def bounds(self, now_s: float, own_stamp: int, own_clock_ms: int) -> tuple[np.ndarray, np.ndarray]:
        """The adopt and refuse bounds (ms) of every agent's stamp at ``now_s``.

        ``own_stamp`` is this agent's newest stamp, ``own_clock_ms`` its stamp clock now (what its
        next stamp is at least). Agents never heard directly are bounded by this clock plus
        ``offset_ms``, clamped there and never refused.
        """
        elapsed = np.maximum(0.0, (now_s - self.since) * 1000.0)
        known = self.heard >= 0
        base = np.where(known, self.heard.astype(np.float64) + elapsed, float(own_clock_ms + self.offset_ms))
        base[self.me] = float(max(own_stamp, own_clock_ms))
        adopt = np.minimum(base + np.where(known, self.margin_ms, 0), float(MAX_STAMP))
        adopt[self.me] = min(base[self.me] + self.margin_ms, float(MAX_STAMP))
        refuse = np.where(known, np.minimum(base + 2 * self.margin_ms, float(MAX_STAMP)), float(MAX_STAMP))
        refuse[self.me] = min(base[self.me] + 2 * self.margin_ms, float(MAX_STAMP))
        return adopt.astype(np.int64), refuse.astype(np.int64)

    def check(self, sender: int, s: np.ndarray, now_s: float, own_stamp: int, own_clock_ms: int) -> StampCheck:
        """Check the clock vector ``s`` of a bid from ``sender`` (who has just been heard, see
        :meth:`hear`); the sender's own entry is its own word and is not bounded here.

        Most relayed stamps are at most what this receiver heard from their agent itself (its
        beats are fresh), which every bound admits: that case is decided without the bounds."""
        within = s <= self.floor
        within[sender] = True
        within[self.me] = s[self.me] <= own_stamp
        if within.all():
            return StampCheck(None, 0, 0, s)
        adopt, refuse = self.bounds(now_s, own_stamp, own_clock_ms)
        adopt[sender] = refuse[sender] = MAX_STAMP
        over = s > refuse
        if over.any():
            m = int(np.argmax(np.where(over, s - refuse, -1)))
            return StampCheck(m, int(s[m]), int(refuse[m]), s)
        clamp = s > adopt
        if not clamp.any():
            return StampCheck(None, 0, 0, s)
        return StampCheck(None, 0, 0, np.minimum(s, adopt), int(clamp.sum()))
