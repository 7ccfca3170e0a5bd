"""Consensus for many receivers at once (``core/consensus_many.py``) against the message-by-message reference."""

from dataclasses import dataclass

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.cbba import CbbaEngine, step_all
from aicbba_daemon.core.consensus import NONE, apply_message
from aicbba_daemon.core.consensus_many import apply_inboxes
from aicbba_daemon.core.generate import generate

N_AGENTS = 5


@dataclass(frozen=True)
class Msg:
    sender: int
    y: np.ndarray
    z: np.ndarray
    s: np.ndarray


def reference(i, y, z, s, inbox):
    """The engine's loop: skip stale messages, apply the others one by one."""
    touched, stale = False, 0
    for m in inbox:
        if m.s[m.sender] <= s[m.sender]:
            stale += 1
        else:
            touched |= apply_message(i, y, z, s, m.sender, m.y, m.z, m.s)
    return touched, stale


@st.composite
def views(draw, n_tasks):
    z = np.array(draw(st.lists(st.integers(NONE, N_AGENTS - 1), min_size=n_tasks, max_size=n_tasks)), np.int32)
    y = np.array(draw(st.lists(st.sampled_from([1.0, 2.0, 3.5]), min_size=n_tasks, max_size=n_tasks)))
    y[z == NONE] = 0.0
    s = np.array(draw(st.lists(st.integers(0, 3), min_size=N_AGENTS, max_size=N_AGENTS)), np.int64)
    return y, z, s


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_many_receivers_equal_message_by_message(data):
    """Random views and inboxes (shared, repeated, stale and fresh messages, up to 40 tasks, so both
    the scalar and the vectorised table of ``apply_message`` are exercised): every receiver ends with
    the entries, clocks, touched flag and stale count of the reference loop."""
    n_tasks = data.draw(st.sampled_from([1, 3, 40]))
    pool = []
    for _ in range(data.draw(st.integers(1, 6))):
        y, z, s = data.draw(views(n_tasks))
        pool.append(Msg(data.draw(st.integers(0, N_AGENTS - 1)), y, z, s))
    receivers = data.draw(st.lists(st.integers(0, N_AGENTS - 1), min_size=1, max_size=4))
    rows = [data.draw(views(n_tasks)) for _ in receivers]
    boxes = [
        data.draw(st.lists(st.sampled_from([m for m in pool if m.sender != i] or [None]), max_size=8))
        for i in receivers
    ]
    boxes = [[m for m in box if m is not None] for box in boxes]
    y, z, s = (np.stack([r[f] for r in rows]) for f in range(3))
    touched, stale = apply_inboxes(np.array(receivers), y, z, s, boxes)
    for r, (i, box) in enumerate(zip(receivers, boxes)):
        ry, rz, rs = (a.copy() for a in rows[r])
        assert (touched[r], stale[r]) == reference(i, ry, rz, rs, box)
        assert np.array_equal(y[r], ry) and np.array_equal(z[r], rz) and np.array_equal(s[r], rs)


def test_a_message_sent_twice_is_stale_the_second_time():
    """One receiver, the same fresh message twice: applied once, counted stale once."""
    m = Msg(1, np.array([4.0]), np.array([1], np.int32), np.array([0, 2], np.int64))
    y, z, s = np.zeros((1, 1)), np.full((1, 1), NONE, np.int32), np.zeros((1, 2), np.int64)
    touched, stale = apply_inboxes(np.array([0]), y, z, s, [[m, m]])
    assert touched.tolist() == [True] and stale.tolist() == [1]
    assert z.tolist() == [[1]] and y.tolist() == [[4.0]] and s.tolist() == [[0, 2]]


def test_step_all_equals_step():
    """Four agents over a ring-like exchange with mixed heuristics and a departed agent: step_all's
    states and messages equal those of each engine's own step, round after round."""
    problem = generate("uniform", 4, 30, 3).problem
    heur = ["H1", "H1", "H3", "H1"]
    engines = [CbbaEngine(problem, i, heur[i]) for i in range(4)]
    states = [e.initial_state() for e in engines]
    msgs = [e.message(st) for e, st in zip(engines, states)]
    departed = [frozenset(), frozenset({3}), frozenset(), frozenset()]
    for rnd in range(1, 8):
        boxes = [[msgs[(i + 1) % 4], msgs[(i + 2) % 4], msgs[(i + 1) % 4]] for i in range(4)]
        fast = step_all(engines, states, boxes, [rnd] * 4, departed)
        slow = [CbbaEngine(problem, i, heur[i]).step(states[i], boxes[i], rnd, departed[i]) for i in range(4)]
        for (a, ma), (b, mb) in zip(fast, slow):
            assert (a.bundle, a.path, a.bids, a.stale_messages, a.heuristic_mismatches) == (
                b.bundle,
                b.path,
                b.bids,
                b.stale_messages,
                b.heuristic_mismatches,
            )
            for f in ("y", "z", "s"):
                assert np.array_equal(getattr(a, f), getattr(b, f)) and np.array_equal(getattr(ma, f), getattr(mb, f))
        states, msgs = [a for a, _ in fast], [m for _, m in fast]
    assert sum(st.heuristic_mismatches for st in states) > 0 and sum(st.stale_messages for st in states) > 0
