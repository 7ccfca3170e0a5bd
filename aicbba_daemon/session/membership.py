"""Who is alive: a liveliness token present and a heartbeat heard within ``dead_s``.

A killed process loses its token within milliseconds; a silent host loses it after zenoh's lease;
a hung process keeps its token (zenoh's threads live on) but stops its heartbeats, which the
timeout catches. Both the daemons and the orchestrator use this same rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Membership:
    """Liveness of agents ``0..n-1``; times in seconds on the observer's own clock.

    ``since`` is when observation began: an agent with a token but never heard counts as alive
    for ``dead_s`` after ``since`` (or after its token appeared), giving it time to speak.
    """

    n: int
    dead_s: float
    since: float = 0.0
    token: list[bool] = field(default_factory=list)
    heard: list[float] = field(default_factory=list)
    live: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.token = self.token or [False] * self.n
        self.heard = self.heard or [self.since] * self.n

    def set_token(self, i: int, present: bool, now: float) -> None:
        """A liveliness token of agent ``i`` appeared or vanished."""
        if present and not self.token[i]:
            self.heard[i] = max(self.heard[i], now)
        self.token[i] = present

    def beat(self, i: int, now: float) -> None:
        """A heartbeat (any status message) of agent ``i`` arrived."""
        self.heard[i] = max(self.heard[i], now)

    def grace(self, now: float) -> None:
        """The observer itself was stalled: everyone counts as heard ``now`` (the silence was its own)."""
        self.heard = [max(h, now) for h in self.heard]

    def is_alive(self, i: int, now: float) -> bool:
        """Token present and heard within ``dead_s``."""
        return self.token[i] and now - self.heard[i] <= self.dead_s

    def sweep(self, now: float) -> tuple[list[int], list[int]]:
        """Update :attr:`live`; return the agents that (departed, joined) since the last sweep."""
        now_live = {i for i in range(self.n) if self.is_alive(i, now)}
        departed = sorted(self.live - now_live)
        joined = sorted(now_live - self.live)
        self.live = now_live
        return departed, joined
