"""Scheduled departures (and rejoins) for the in-process simulator.

A :class:`Departure` says that an agent leaves the network at a round: from then on it neither
steps nor sends, and what is sent to it is lost (messages it sent earlier may still be in
flight). Every surviving agent releases it (``CbbaEngine.release_agent``) a few rounds later, at
its own round, as the daemons do when a heartbeat times out or a liveliness token vanishes: the
rounds are drawn per survivor from a seeded RNG, so survivors apply the release at different
times. An optional ``rejoin`` brings the agent back with a fresh engine state and a clock that
has moved on (a restarted host), heard again by everyone from that round.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Departure:
    """Agent ``agent`` leaves at round ``at`` (1-based: it does not step in that round).

    Each survivor releases it at ``at + release + U{0..spread}``; with ``rejoin`` set the agent
    comes back at that round (after every survivor released it).
    """

    agent: int
    at: int
    release: int = 1
    spread: int = 0
    rejoin: int | None = None

    def __post_init__(self) -> None:
        if self.at < 1:
            raise ValueError(f"departures: 'at' must be a round >= 1 (got {self.at})")
        if self.release < 0 or self.spread < 0:
            raise ValueError(f"departures: release and spread must be >= 0 (got {self.release}, {self.spread})")
        if self.rejoin is not None and self.rejoin <= self.at + self.release + self.spread:
            raise ValueError(
                f"departures: rejoin must come after every release (round > "
                f"{self.at + self.release + self.spread}, got {self.rejoin})"
            )


class Schedule:
    """The rounds at which agents leave, are released by each survivor, and rejoin."""

    def __init__(self, departures: Sequence[Departure], n_agents: int, seed: int) -> None:
        self.departures = tuple(departures)
        seen: set[int] = set()
        for d in self.departures:
            if not 0 <= d.agent < n_agents:
                raise ValueError(f"departures: agent {d.agent} out of range 0..{n_agents - 1}")
            if d.agent in seen:
                raise ValueError(f"departures: agent {d.agent} departs twice")
            seen.add(d.agent)
        rng = np.random.default_rng([seed, 0x5EED])
        #: (round, releaser, departed) for every survivor of every departure, sorted by round.
        self.releases: list[tuple[int, int, int]] = []
        for d in self.departures:
            for i in range(n_agents):
                if i != d.agent:
                    extra = int(rng.integers(0, d.spread + 1)) if d.spread else 0
                    self.releases.append((d.at + d.release + extra, i, d.agent))
        self.releases.sort()
        events = [d.at for d in self.departures] + [r for r, _, _ in self.releases]
        events += [d.rejoin for d in self.departures if d.rejoin is not None]
        #: The last round at which anything is scheduled (0 without departures).
        self.last_event = max(events, default=0)

    def leaving(self, rnd: int) -> list[int]:
        """Agents that leave at round ``rnd``."""
        return [d.agent for d in self.departures if d.at == rnd]

    def rejoining(self, rnd: int) -> list[int]:
        """Agents that come back at round ``rnd``."""
        return [d.agent for d in self.departures if d.rejoin == rnd]

    def released(self, rnd: int) -> list[tuple[int, int]]:
        """The (releaser, departed) pairs due at round ``rnd``."""
        return [(i, k) for r, i, k in self.releases if r == rnd]
