"""A mission's timers and the rules of which deliveries a session skips (docs/protocol.md,
"Lifecycle of an agent"): plain values the daemon and the simulator hand to each
:class:`~.session.AgentSession`."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BEATS_PER_TIMEOUT", "Rules", "Timing", "beat_interval"]


@dataclass(frozen=True)
class Timing:
    """A mission's timers in seconds: the consensus period (the fastest a full bid is re-sent),
    the heartbeat timeout after which a silent agent is released, the quiet time after which a
    view is settled, the beat interval (the daemon's heartbeats, ``beat_interval``) and the
    takeover delay (a departed agent's executing tasks are released this long after its other
    tasks; the daemons: one heartbeat timeout). The simulator's rounds use none of them (the
    defaults never fire, or release at once)."""

    period_s: float = 1.0
    dead_s: float = math.inf
    settle_s: float = math.inf
    beat_s: float = math.inf
    takeover_s: float = 0.0  # a departed agent's executing tasks stay its own this much longer


def beat_interval(dead_s: float) -> float:
    """The beat interval for a heartbeat timeout: four beats per timeout, so an agent is released
    only after four beats in a row went missing (docs/protocol.md, "beat")."""
    return dead_s / BEATS_PER_TIMEOUT


BEATS_PER_TIMEOUT = 4


@dataclass(frozen=True)
class Rules:
    """Which deliveries a session skips before its step.

    ``skip_repeats``: an exact repeat of a sender's last delivery (compared with ``==``: payload
    bytes in the daemon). ``skip_agreeing``: a message whose winners and bids equal this agent's
    own (after its first step): it carries nothing but newer clock stamps, and skipping it lets a
    settled swarm fall silent. The daemon skips both; the simulator only what its config says.

    ``on_change`` (the daemon): the full bid is sent when the state changed, and re-sent (at most
    once a period) only while a live neighbour's digest differs from this agent's own; heartbeats
    are beats. Off (the simulator's rounds): the full bid is re-sent every period as well.
    """

    skip_repeats: bool = True
    skip_agreeing: bool = True
    on_change: bool = False
