"""The CBBA agent as a pure step: state + inbox -> state + message, no hidden inputs."""

import numpy as np

from aicbba_daemon.core.cbba import NONE, CbbaEngine, changed, digest
from aicbba_daemon.core.generate import generate


def two_engines(h="H1"):
    p = generate("uniform", 2, 8, 5).problem
    return p, CbbaEngine(p, 0, h), CbbaEngine(p, 1, h)


def test_step_is_pure_and_deterministic():
    """Stepping the same state on the same inbox twice gives identical results and mutates nothing."""
    p, e0, e1 = two_engines()
    s1, m1 = e1.step(e1.initial_state(), [], 1)
    s0 = e0.initial_state()
    before = (s0.y.copy(), s0.z.copy(), m1.y.copy(), m1.z.copy())
    a, ma = e0.step(s0, [m1], 2)
    b, mb = CbbaEngine(p, 0, "H1").step(s0, [m1], 2)
    assert digest(a) == digest(b) and a.bundle == b.bundle and a.path == b.path
    np.testing.assert_array_equal(a.s, b.s)
    for old, now in zip(before, (s0.y, s0.z, m1.y, m1.z)):
        np.testing.assert_array_equal(old, now)


def test_two_agents_converge_and_agree():
    """Exchanging messages until nothing changes leaves both agents with the same winners and bids."""
    p, e0, e1 = two_engines()
    s0, s1 = e0.initial_state(), e1.initial_state()
    m0 = m1 = None
    for t in range(1, 30):
        n0, m0n = e0.step(s0, [m1] if m1 else [], t)
        n1, m1n = e1.step(s1, [m0] if m0 else [], t)
        done = not changed(s0, n0) and not changed(s1, n1) and t > 2
        s0, s1, m0, m1 = n0, n1, m0n, m1n
        if done:
            break
    assert digest(s0) == digest(s1)
    assert not set(s0.bundle) & set(s1.bundle)
    assert all(s0.z[j] == 0 for j in s0.bundle) and all(s1.z[j] == 1 for j in s1.bundle)


def test_own_clock_is_stamped_from_now():
    """The agent's own timestamp is max(previous + 1, now): monotone, and newer after a restart."""
    _, e0, _ = two_engines()
    s, _ = e0.step(e0.initial_state(), [], 100)
    assert s.s[0] == 100
    s, _ = e0.step(s, [], 50)
    assert s.s[0] == 101


def test_heuristic_mismatch_is_counted_and_ignored():
    """A message bid with another heuristic does not touch the state and is counted."""
    p, e0, _ = two_engines("H1")
    other = CbbaEngine(p, 1, "H2")
    _, m = other.step(other.initial_state(), [], 1)
    s0, _ = e0.step(e0.initial_state(), [], 1)
    s1, _ = e0.step(s0, [m], 2)
    assert s1.heuristic_mismatches == 1
    assert digest(s1) == digest(s0)


def test_release_agent_frees_its_tasks_and_blocks_stale_info():
    """Proves the tombstone is in agent 1's own clock domain: after the release its tasks are free,
    ``s[1]`` is the last stamp heard of agent 1 plus one (the releaser's ``now`` plays no part),
    the departed agent's old message is not adopted again, and its next life is heard."""
    p, e0, e1 = two_engines()
    s1, m1 = e1.step(e1.initial_state(), [], 1)
    s0, _ = e0.step(e0.initial_state(), [m1], 1)
    held = np.flatnonzero(s0.z == 1)
    assert held.size
    r = e0.release_agent(s0, 1)
    assert (r.z[held] != 1).all()
    assert r.s[1] == s0.s[1] + 1 == 2
    r2, _ = e0.step(r, [m1], 6_000_000)  # the stale message from the departed agent's old life
    assert not (r2.z == 1).any() and r2.stale_messages == 1
    s1b, m1b = e1.step(e1.initial_state(), [], 10)  # its new life, with a newer clock
    r3, _ = e0.step(r2, [m1b], 6_000_001)
    assert r3.s[1] == 10 and set(np.flatnonzero(r3.z == 1)) == set(s1b.bundle)


def test_restarted_agent_with_a_lagging_clock_is_heard_at_once():
    """Proves a restart is heard at its first message even when its wall clock lags every other
    agent's by 10 minutes: the releasers' clocks (here 10 min ahead) never enter the tombstone.
    (With the old rule ``s[k] := max(s[k] + 1, releaser's now)`` this message was stale.)"""
    p = generate("uniform", 3, 9, 4).problem
    engines = [CbbaEngine(p, i, "H2") for i in range(3)]
    t = 1_800_000_000_000  # the others' wall clock, ms
    lag = 600_000
    s2, m2 = engines[2].step(engines[2].initial_state(), [], t - lag)
    s0, _ = engines[0].step(engines[0].initial_state(), [m2], t)
    s1, _ = engines[1].step(engines[1].initial_state(), [m2], t)
    assert (s0.z == 2).any()
    s0 = engines[0].release_agent(s0, 2)
    s0, _ = engines[0].step(s0, [], t + 5_000)
    assert not (s0.z == 2).any()
    reborn, m2b = engines[2].step(engines[2].initial_state(), [], t - lag + 6_000)  # restarted 6 s later
    assert reborn.bundle
    after, _ = engines[0].step(s0, [m2b], t + 6_001)
    assert after.stale_messages == s0.stale_messages
    assert after.s[2] == t - lag + 6_000
    assert set(np.flatnonzero(after.z == 2)) & set(reborn.bundle)


def test_departed_claims_relayed_by_a_neighbour_stay_reset():
    """Proves the ``departed`` mask: agent 0 released agent 2, then hears agent 1 relay a claim of
    agent 2 newer than 0's tombstone (1 heard 2 later than 0 did). Without the mask consensus
    adopts it and the departed winner comes back; with it the task stays free, and messages sent
    by the departed agent itself are skipped while it stays departed."""
    p = generate("uniform", 3, 9, 4).problem
    e0, e1, e2 = (CbbaEngine(p, i, "H2") for i in range(3))
    s2a, m2a = e2.step(e2.initial_state(), [], 100)
    s0, _ = e0.step(e0.initial_state(), [m2a], 100)
    s2b, m2b = e2.step(s2a, [], 200)  # heard by agent 1 only
    s1, m1 = e1.step(e1.initial_state(), [m2b], 150)
    assert (m1.z == 2).any() and m1.s[2] == 200
    released = e0.release_agent(s0, 2)
    assert released.s[2] == 101
    unmasked, _ = e0.step(released, [m1], 300)
    assert (unmasked.z == 2).any()  # the relayed claim brings the departed winner back
    masked, _ = e0.step(released, [m1], 300, departed=frozenset({2}))
    assert not (masked.z == 2).any()
    direct, _ = e0.step(masked, [m2b], 301, departed=frozenset({2}))
    assert not (direct.z == 2).any() and direct.s[2] == masked.s[2]


def test_a_lock_in_the_last_bid_of_an_agent_released_meanwhile_is_kept_for_its_takeover_delay():
    """Agent 2 locks a task (its robot started it) and broadcasts; agent 0 releases agent 2 (its
    token vanished) before that bid is delivered. Within 2's takeover delay (``locks_kept``) the
    bid is read: the lock is kept and 2's other claims stay reset; past the delay (no
    ``locks_kept``) the bid is skipped as any departed agent's."""
    from dataclasses import replace

    from aicbba_daemon.core.cbba import LOCK_BID

    p = generate("uniform", 3, 9, 4).problem
    e0, e2 = CbbaEngine(p, 0, "H1"), CbbaEngine(p, 2, "H1")
    s2, m2 = e2.step(e2.initial_state(), [], 100)
    assert len(s2.bundle) >= 2
    s0, _ = e0.step(e0.initial_state(), [m2], 100)
    j, other = s2.bundle[0], s2.bundle[1]
    y, z = s2.y.copy(), s2.z.copy()
    y[j] = LOCK_BID
    locked, lock_msg = e2.step(replace(s2, y=y, z=z), [], 200)
    assert lock_msg.y[j] >= LOCK_BID and lock_msg.z[j] == 2
    released = e0.release_agent(s0, 2, keep_locks=True)
    kept, _ = e0.step(released, [lock_msg], 300, departed=frozenset({2}), locks_kept=frozenset({2}))
    assert kept.z[j] == 2 and kept.y[j] >= LOCK_BID
    assert kept.z[other] != 2  # its unlocked claims stay released
    skipped, _ = e0.step(released, [lock_msg], 300, departed=frozenset({2}))
    assert skipped.z[j] != 2


def test_release_own_drops_the_bundle_and_rebids_with_newer_stamps():
    """Proves ``release_own``: the agent's claims, bundle and path are gone at once (its state
    then holds no task it claims), needs_build is set, and the next step re-bids from the current
    view with a stamp newer than any of its earlier life, so the others, who released it, hear it."""
    p, e0, e1 = two_engines("H2")
    s0, m0 = e0.step(e0.initial_state(), [], 1000)
    assert s0.bundle
    own = e0.release_own(s0)
    assert own.bundle == () and own.path == () and own.needs_build and not (own.z == 0).any()
    np.testing.assert_array_equal(own.s, s0.s)
    rebid, m = e0.step(own, [], 5000)
    assert rebid.bundle and m.s[0] == 5000
    other, _ = e1.step(e1.release_agent(e1.step(e1.initial_state(), [m0], 1000)[0], 0), [m], 5001)
    assert set(np.flatnonzero(other.z == 0)) == set(rebid.bundle)


def test_base_path_and_allowed_mask():
    """Base-path tasks stay in the path and are never bid; only allowed tasks are bid on."""
    p = generate("loose", 1, 6, 1).problem
    allowed = np.array([False, True, True, False, False, False])
    eng = CbbaEngine(p, 0, "H2", base_path=[0, 3], allowed=allowed)
    s, _ = eng.step(eng.initial_state(), [], 1)
    assert set(s.bundle) <= {1, 2}
    assert {0, 3} <= set(s.path)
    assert s.z[0] == NONE and s.z[3] == NONE


def test_step_after_release_reauctions_without_messages():
    """The tasks a departed agent held are bid on at the very next step, even with an empty inbox."""
    p = generate("loose", 2, 6, 2).problem
    e0, e1 = CbbaEngine(p, 0, "H2"), CbbaEngine(p, 1, "H2")  # H2 bids on every feasible task
    s0, m0 = e0.step(e0.initial_state(), [], 1)
    s1, _ = e1.step(e1.initial_state(), [m0], 1)  # agent 0 wins every tie: agent 1 holds nothing
    assert not s1.bundle
    freed = set(np.flatnonzero(s1.z == 0).tolist())
    assert freed
    quiet, _ = e1.step(s1, [], 2)
    assert not quiet.bundle  # nothing changed: nothing to rebuild
    after, _ = e1.step(e1.release_agent(quiet, 0), [], 3)
    assert freed == set(after.bundle)  # loose: no budget, so agent 1 takes every freed task
