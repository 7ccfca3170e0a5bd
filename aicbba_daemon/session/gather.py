"""Gathering (docs/protocol.md, "Where the time goes"): a step waits until bids are due from at
least :data:`GATHER_FRACTION` of the live neighbours, or until the oldest due bid has waited
:data:`GATHER_PERIODS` of a period; a first step, a release or a stall never waits."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .session import AgentSession

GATHER_FRACTION = 0.5
GATHER_PERIODS = 0.1


def gather_wait(session: AgentSession) -> float:
    """How long (s) the oldest due bid may wait for others: none for a first step or after a
    release or a stall (``dirty``), else :data:`GATHER_PERIODS` of a period."""
    if session.dirty or not session.state.steps:
        return 0.0
    return GATHER_PERIODS * session.timing.period_s


def gather_until(session: AgentSession, oldest_due: float | None, senders: Callable[[], set[int]], now: float) -> float:
    """When the due bids should be stepped on: ``now`` once enough senders are due (or nothing
    may wait), else when the oldest due bid (at ``oldest_due``; None: nothing is due) has waited
    :func:`gather_wait`."""
    if oldest_due is None:
        return math.inf
    wait = gather_wait(session)
    if not wait or len(senders()) >= GATHER_FRACTION * len(session.neighbors & session.members.live):
        return now
    return oldest_due + wait
