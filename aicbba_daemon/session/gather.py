"""Gathering (docs/protocol.md, "Where the time goes"): a step waits until bids are due from at
least :data:`GATHER_FRACTION` of the live neighbours, or until the oldest due bid has waited
:data:`GATHER_PERIODS` of a period; a first step, a release or a stall never waits, nor do due
bids that all say the agent's own (y, z): the step skips those (``agreeing``), so waiting would
only delay hearing that the neighbours agree."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from ..core.cbba import BidMessage, digest

GATHER_FRACTION = 0.5
GATHER_PERIODS = 0.1


def gather_wait(at_once: bool, period_s: float) -> float:
    """How long (s) the oldest due bid may wait for others: none when the step must come ``at_once``
    (a first step, or after a release or a stall), else :data:`GATHER_PERIODS` of a period."""
    return 0.0 if at_once else GATHER_PERIODS * period_s


def gather_until(
    wait: float,
    oldest_due: float | None,
    due: Callable[[], Sequence[BidMessage]],
    live_nb: int,
    now: float,
    mine: str | None = None,
) -> float:
    """When the ``due`` bids should be stepped on: ``now`` once enough of the ``live_nb`` live
    neighbours are among their senders, when nothing may ``wait``, or when each says the digest
    ``mine`` (the agent's own, None when the step would read them all), else when the oldest due bid
    (at ``oldest_due``; None: nothing is due) has waited ``wait``."""
    if oldest_due is None:
        return math.inf
    if not wait:
        return now
    msgs = due()
    if len({m.sender for m in msgs}) >= GATHER_FRACTION * live_nb:
        return now
    if mine is not None and all(digest(m) == mine for m in msgs):
        return now
    return oldest_due + wait
