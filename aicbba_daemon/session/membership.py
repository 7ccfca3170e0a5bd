"""Who is alive: a liveliness token present and a heartbeat heard within the agent's timeout.

A killed process loses its token within milliseconds; a silent host loses it after zenoh's lease;
a hung process keeps its token (zenoh's threads live on) but stops its heartbeats, which the
timeout catches. Both the daemons and the orchestrator use this same rule.

The timeout follows what was observed of each agent: :data:`GAP_FACTOR` (3) times the longest of its
last :data:`GAPS_KEPT` heartbeat gaps, never below ``dead_s`` (four beats) nor above
:data:`MAX_STRETCH` times it. An agent that beats on time is found silent ``dead_s`` after its
last beat (a hung agent at 10 x 50: 1.5 s); one whose beats come late because its machine is
starved (gaps of 0.9 s instead of 0.5 s, measured at 50 x 200 on 2 cores: 2.7 s) gets up to
three timeouts before its tasks are released, so a busy agent is not mistaken for a hung one.

A sweep that leaves fewer than half of the most agents ever live at once sets :attr:`Membership.cut_off`:
the observer lost sight of most of the swarm, so the others may well have released it (see
``AgentSession.reincarnate``).

Until an agent's first full message (a bid, or a status at the orchestrator) is heard, its beats
keep it alive for :data:`FIRST_WORD` timeouts each, not one: its first step, its first bid and
the others' first bids are a mission's heaviest moment, and on 2 cores with 50 agents a run of
one agent's beats reached the router together 2 s late, just then.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

#: How many heartbeat timeouts an agent with a token has to be heard for the first time, and
#: between its beats until its first full message (bid or status) is heard.
FIRST_WORD = 2.0
#: The adaptive timeout: this many times the longest recent gap, within 1..MAX_STRETCH dead_s.
GAP_FACTOR = 3.0
GAPS_KEPT = 8
MAX_STRETCH = 3.0


@dataclass
class Membership:
    """Liveness of agents ``0..n-1``; times in seconds on the observer's own clock.

    ``since`` is when observation began: an agent with a token but never heard counts as alive
    for :data:`FIRST_WORD` heartbeat timeouts after ``since`` (or after its token appeared),
    giving it time to read the mission and speak (on a loaded machine the last of 50 agents
    reads a mission up to a second after the first); once heard, for ``dead_s`` after the
    latest heartbeat.
    """

    n: int
    dead_s: float
    since: float = 0.0
    token: list[bool] = field(default_factory=list)
    heard: list[float] = field(default_factory=list)
    live: set[int] = field(default_factory=set)
    spoke: list[bool] = field(default_factory=list)
    gaps: list[deque[float]] = field(default_factory=list)
    timeout: list[float] = field(default_factory=list)
    peak: int = 0  # the most agents live at once
    cut_off: bool = False  # a sweep left fewer than half of :attr:`peak` live (the caller resets it)

    def __post_init__(self) -> None:
        self.token = self.token or [False] * self.n
        self.heard = self.heard or [self.since] * self.n
        self.spoke = self.spoke or [False] * self.n
        self.gaps = self.gaps or [deque(maxlen=GAPS_KEPT) for _ in range(self.n)]
        self.timeout = self.timeout or [self.dead_s] * self.n

    def set_token(self, i: int, present: bool, now: float) -> None:
        """A liveliness token of agent ``i`` appeared or vanished."""
        if present and not self.token[i]:
            self.heard[i] = max(self.heard[i], now)
        self.token[i] = present

    def beat(self, i: int, now: float, *, full: bool = True) -> None:
        """A heartbeat of agent ``i`` arrived: a full message (a bid, a status; ``full``) or a
        beat (``full=False``). Once it sent a full message its timeout follows the gaps."""
        if self.spoke[i] and now > self.heard[i]:
            gaps = self.gaps[i]
            gaps.append(now - self.heard[i])
            self.timeout[i] = min(max(self.dead_s, GAP_FACTOR * max(gaps)), MAX_STRETCH * self.dead_s)
        self.heard[i] = max(self.heard[i], now)
        self.spoke[i] = self.spoke[i] or full

    def carry(self, parent: Membership, moved: Mapping[int, int]) -> None:
        """Go on from ``parent``'s observations (a live mission's child: liveness does not change
        with the mission): each agent's last heartbeat, gaps and timeout, and who was live, for
        the agents ``moved`` maps (parent index -> index here); the tokens stay as they are now.
        A fresh start would count every silent agent live for :data:`FIRST_WORD` timeouts again
        after each task event, so one that hung (or is across a partition) was never released
        while task events came faster than that."""
        for k, i in moved.items():
            self.heard[i], self.spoke[i], self.timeout[i] = parent.heard[k], parent.spoke[k], parent.timeout[k]
            self.gaps[i] = deque(parent.gaps[k], maxlen=GAPS_KEPT)
        self.live = {moved[k] for k in parent.live if k in moved}
        self.peak, self.cut_off = parent.peak, parent.cut_off

    def grace(self, now: float) -> None:
        """The observer itself was stalled: everyone counts as heard ``now`` (the silence was its own)."""
        self.heard = [max(h, now) for h in self.heard]

    def deadline(self, i: int) -> float:
        """When agent ``i`` counts as silent unless heard again (its timeout after its last beat)."""
        return self.heard[i] + (self.timeout[i] if self.spoke[i] else FIRST_WORD * self.dead_s)

    def is_alive(self, i: int, now: float) -> bool:
        """Token present and heard within its timeout (no full message yet: :data:`FIRST_WORD` ``dead_s``)."""
        return self.token[i] and now <= self.deadline(i)

    def sweep(self, now: float) -> tuple[list[int], list[int]]:
        """Update :attr:`live`; return the agents that (departed, joined) since the last sweep."""
        now_live = {i for i in range(self.n) if self.is_alive(i, now)}
        departed = sorted(self.live - now_live)
        joined = sorted(now_live - self.live)
        self.live = now_live
        if departed and 2 * len(now_live) < self.peak:
            self.cut_off = True
        self.peak = max(self.peak, len(now_live))
        return departed, joined
