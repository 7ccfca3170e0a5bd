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
    """After agent 1 departs, its tasks are free; its old message is no longer adopted."""
    p, e0, e1 = two_engines()
    s1, m1 = e1.step(e1.initial_state(), [], 1)
    s0, _ = e0.step(e0.initial_state(), [m1], 1)
    held = np.flatnonzero(s0.z == 1)
    assert held.size
    r = e0.release_agent(s0, 1, now=5)
    assert (r.z[held] != 1).all()
    assert r.s[1] >= 5
    r2, _ = e0.step(r, [m1], 6)  # the stale message from the departed agent's old life
    assert not (r2.z == 1).any()
    s1b, m1b = e1.step(e1.initial_state(), [], 10)  # its new life, with a newer clock
    r3, _ = e0.step(r2, [m1b], 11)
    assert r3.s[1] == 10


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
    after, _ = e1.step(e1.release_agent(quiet, 0, now=3), [], 3)
    assert freed == set(after.bundle)  # loose: no budget, so agent 1 takes every freed task
