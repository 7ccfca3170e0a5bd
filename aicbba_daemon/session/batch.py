"""Sessions stepped together: the simulator's synchronous rounds."""

from __future__ import annotations

from collections.abc import Sequence

from ..core.cbba import BidMessage, step_all
from .session import AgentSession


def step_sessions(
    sessions: Sequence[AgentSession], inboxes: Sequence[Sequence[BidMessage]], stamps: Sequence[int], now: float
) -> list[tuple[bool, BidMessage]]:
    """Step every session on its inbox at once (consensus vectorised across agents by
    ``core.cbba.step_all``; equal to stepping each); per session whether it changed, and the
    message to broadcast."""
    stepped = step_all(
        [s.engine for s in sessions],
        [s.state for s in sessions],
        inboxes,
        stamps,
        [frozenset(s.departed) for s in sessions],
        [frozenset(s.taking) for s in sessions],
    )
    return [(s.adopt(new, now), msg) for s, (new, msg) in zip(sessions, stepped)]
