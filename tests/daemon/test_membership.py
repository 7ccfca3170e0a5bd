"""Liveness = token present and a heartbeat within the timeout (catches killed and hung agents);
the timeout follows each agent's observed heartbeat gaps (a starved agent is not a hung one)."""

from __future__ import annotations

import pytest

from aicbba_daemon.session.membership import FIRST_WORD, MAX_STRETCH, Membership


def test_token_and_heartbeat_rules():
    """A token alone keeps an agent alive for FIRST_WORD timeouts; a lost token or silence departs it."""
    m = Membership(3, dead_s=1.0, since=0.0)
    for i in range(3):
        m.set_token(i, True, 0.0)
    assert m.sweep(0.5) == ([], [0, 1, 2])
    m.beat(0, 1.3)
    m.beat(1, 1.3)
    assert m.sweep(1.9) == ([], [])  # 2 never heard: it has FIRST_WORD = 2 timeouts to speak
    assert m.sweep(2.1) == ([2], [])  # silent past them: hung
    m.set_token(1, False, 2.15)
    assert m.sweep(2.15) == ([1], [])  # 1 lost its token: killed
    m.beat(2, 2.2)
    assert m.sweep(2.2) == ([], [2])  # 2 speaks again: back
    m.set_token(1, True, 2.3)
    assert m.sweep(2.3) == ([], [1])  # a new token restarts the grace period
    assert m.live == {0, 1, 2}  # 0 beat 1.0 s ago (one timeout holds), 1 has a new token, 2 heard
    assert m.sweep(1.3 + 1.01) == ([0], [])  # 0 silent past its timeout


def test_an_agent_that_beats_on_time_is_found_one_timeout_after_its_last_beat():
    """Beats every quarter timeout: the timeout stays dead_s, so a hang is found dead_s after the last beat."""
    m = Membership(2, dead_s=1.0)
    m.set_token(1, True, 0.0)
    for k in range(1, 20):
        m.beat(1, k * 0.25)
    last = 19 * 0.25
    assert m.timeout[1] == pytest.approx(1.0)
    assert m.is_alive(1, last + 0.99) and not m.is_alive(1, last + 1.01)


def test_late_beats_stretch_the_timeout_within_its_cap():
    """Gaps of 0.6 s (a starved sender beating every 0.25 s) give 3 x 0.6 = 1.8 s; a gap of 2 s
    gives the cap, MAX_STRETCH timeouts, and never more; back on time, the stretch decays after
    the kept gaps have passed."""
    m = Membership(2, dead_s=1.0)
    m.set_token(1, True, 0.0)
    t = 0.0
    for _ in range(5):
        t += 0.6
        m.beat(1, t)
    assert m.timeout[1] == pytest.approx(1.8)
    assert m.is_alive(1, t + 1.7) and not m.is_alive(1, t + 1.9)
    t += 2.0
    m.beat(1, t)
    assert m.timeout[1] == pytest.approx(MAX_STRETCH)
    for _ in range(8):
        t += 0.25
        m.beat(1, t)
    assert m.timeout[1] == pytest.approx(1.0)


def test_first_word_grace_is_two_timeouts():
    assert FIRST_WORD == 2.0
    m = Membership(2, dead_s=1.5, since=10.0)
    m.set_token(1, True, 10.0)
    assert m.is_alive(1, 12.9) and not m.is_alive(1, 13.1)


def test_beats_before_the_first_full_message_keep_first_word_each():
    """Beats alone (no bid or status yet: the agent's first step is still running) keep it alive
    FIRST_WORD timeouts after each one; its first full message starts the adaptive timeout."""
    m = Membership(2, dead_s=1.0)
    m.set_token(1, True, 0.0)
    m.beat(1, 0.5, full=False)
    assert m.is_alive(1, 0.5 + FIRST_WORD - 0.01) and not m.is_alive(1, 0.5 + FIRST_WORD + 0.01)
    m.beat(1, 2.0, full=False)  # a run of beats late by 1.5 s: still alive
    assert m.is_alive(1, 3.9)
    m.beat(1, 2.25)  # the first bid
    for k in range(1, 12):
        m.beat(1, 2.25 + k * 0.25, full=False)
    last = 2.25 + 11 * 0.25
    assert m.timeout[1] == pytest.approx(1.0)  # gaps of 0.25 s: one timeout
    assert m.is_alive(1, last + 0.99) and not m.is_alive(1, last + 1.01)
