"""Liveness = token present and a heartbeat within the timeout (catches killed and hung agents)."""

from __future__ import annotations

from aicbba_daemon.session.membership import Membership


def test_token_and_heartbeat_rules():
    """A token alone keeps an agent alive for one timeout; a lost token or silence departs it."""
    m = Membership(3, dead_s=1.0, since=0.0)
    for i in range(3):
        m.set_token(i, True, 0.0)
    assert m.sweep(0.5) == ([], [0, 1, 2])
    m.beat(0, 1.2)
    m.beat(1, 1.2)
    assert m.sweep(1.5) == ([2], [])  # 2 silent for 1.5 s: hung
    m.set_token(1, False, 1.6)
    assert m.sweep(1.6) == ([1], [])  # 1 lost its token: killed
    m.beat(2, 1.7)
    assert m.sweep(1.7) == ([], [2])  # 2 speaks again: back
    m.set_token(1, True, 2.0)
    assert m.sweep(2.0) == ([], [1])  # a new token restarts the grace period
    assert m.live == {0, 1, 2}  # 0 beat 0.8 s ago, 1 has a new token, 2 beat 0.3 s ago
