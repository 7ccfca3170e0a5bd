"""The CBBA consensus decision table (Choi, Brunet, How 2009, Table 1), one test per rule and branch.

Receiver i = 0, sender k = 1, third agents m = 2 and n = 3, one task. ``newer(a)`` means the
sender's timestamp about agent a is larger than the receiver's. Rows 9, 11, 12 and 13 also
resolve equal news of m (see ``core/consensus.py``, "Equal news"): the ``same-news`` cases.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.consensus import NONE, Action, apply_message, decide, decide_one, release_outbid

I, K, M, N = 0, 1, 2, 3
U, R, L = Action.UPDATE, Action.RESET, Action.LEAVE


def stamps(newer=(), older=()):
    """Receiver and sender clock vectors where the sender is newer about ``newer``, older about ``older``."""
    s_i = np.full(4, 5, dtype=np.int64)
    s_k = s_i.copy()
    for a in newer:
        s_k[a] = 9
    for a in older:
        s_i[a] = 9
    return s_i, s_k


# (id, z_kj, y_kj, z_ij, y_ij, sender newer about, sender older about, expected action)
CASES = [
    ("row1-k-i-higher-bid-updates", K, 8.0, I, 5.0, (), (), U),
    ("row1-k-i-lower-bid-leaves", K, 3.0, I, 5.0, (), (), L),
    ("row1-k-i-equal-bid-lower-index-keeps", K, 5.0, I, 5.0, (), (), L),
    ("row2-k-k-updates", K, 3.0, K, 5.0, (), (), U),
    ("row3-k-m-newer-about-m-updates", K, 3.0, M, 5.0, (M,), (), U),
    ("row3-k-m-higher-bid-updates", K, 8.0, M, 5.0, (), (), U),
    ("row3-k-m-older-and-lower-leaves", K, 3.0, M, 5.0, (), (M,), L),
    ("row4-k-none-updates", K, 3.0, NONE, 0.0, (), (), U),
    ("row5-i-i-leaves", I, 3.0, I, 5.0, (M,), (), L),
    ("row6-i-k-resets", I, 3.0, K, 5.0, (), (), R),
    ("row7-i-m-newer-about-m-resets", I, 3.0, M, 5.0, (M,), (), R),
    ("row7-i-m-not-newer-leaves", I, 3.0, M, 5.0, (), (M,), L),
    ("row8-i-none-leaves", I, 3.0, NONE, 0.0, (), (), L),
    ("row9-m-i-newer-and-higher-updates", M, 8.0, I, 5.0, (M,), (), U),
    ("row9-m-i-newer-but-lower-leaves", M, 3.0, I, 5.0, (M,), (), L),
    ("row9-m-i-higher-same-news-updates", M, 8.0, I, 5.0, (), (), U),
    ("row9-m-i-higher-but-older-leaves", M, 8.0, I, 5.0, (), (M,), L),
    ("row9-m-i-lower-same-news-leaves", M, 3.0, I, 5.0, (), (), L),
    ("row10-m-k-newer-updates", M, 3.0, K, 5.0, (M,), (), U),
    ("row10-m-k-not-newer-resets", M, 3.0, K, 5.0, (), (), R),
    ("row11-m-m-newer-updates", M, 3.0, M, 5.0, (M,), (), U),
    ("row11-m-m-not-newer-leaves", M, 3.0, M, 5.0, (), (M,), L),
    ("row11-m-m-same-news-higher-updates", M, 8.0, M, 5.0, (), (), U),
    ("row11-m-m-same-news-lower-leaves", M, 3.0, M, 5.0, (), (), L),
    ("row12-m-n-newer-about-both-updates", M, 3.0, N, 5.0, (M, N), (), U),
    ("row12-m-n-newer-about-m-and-higher-updates", M, 8.0, N, 5.0, (M,), (), U),
    ("row12-m-n-newer-about-m-same-about-n-lower-updates", M, 3.0, N, 5.0, (M,), (), U),
    ("row12-m-n-newer-about-m-older-about-n-lower-leaves", M, 3.0, N, 5.0, (M,), (N,), L),
    ("row12-m-n-newer-about-n-older-about-m-resets", M, 8.0, N, 5.0, (N,), (M,), R),
    ("row12-m-n-newer-about-n-same-about-m-updates", M, 3.0, N, 5.0, (N,), (), U),
    ("row12-m-n-same-news-higher-updates", M, 8.0, N, 5.0, (), (), U),
    ("row12-m-n-same-news-lower-leaves", M, 3.0, N, 5.0, (), (), L),
    ("row12-m-n-same-about-m-older-about-n-leaves", M, 8.0, N, 5.0, (), (N,), L),
    ("row13-m-none-newer-updates", M, 3.0, NONE, 0.0, (M,), (), U),
    ("row13-m-none-older-leaves", M, 3.0, NONE, 0.0, (), (M,), L),
    ("row13-m-none-same-news-updates", M, 3.0, NONE, 0.0, (), (), U),
    ("row14-none-i-leaves", NONE, 0.0, I, 5.0, (M,), (), L),
    ("row15-none-k-updates", NONE, 0.0, K, 5.0, (), (), U),
    ("row16-none-m-newer-updates", NONE, 0.0, M, 5.0, (M,), (), U),
    ("row16-none-m-not-newer-leaves", NONE, 0.0, M, 5.0, (), (M,), L),
    ("row16-none-m-same-news-leaves", NONE, 0.0, M, 5.0, (), (), L),
    ("row17-none-none-leaves", NONE, 0.0, NONE, 0.0, (M, N), (), L),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_decision_table_rule(case):
    """Each rule gives the table's action, in the scalar rules, the vectorised form and in place."""
    _, zk, yk, zi, yi, newer, older, expected = case
    s_i, s_k = stamps(newer, older)
    assert decide_one(I, K, yi, zi, yk, zk, s_i, s_k) == expected
    vec = decide(I, K, np.array([yi]), np.array([zi], np.int32), s_i, np.array([yk]), np.array([zk], np.int32), s_k)
    assert vec[0] == expected
    y, z = np.array([yi]), np.array([zi], dtype=np.int32)
    apply_message(I, y, z, s_i.copy(), K, np.array([yk]), np.array([zk], np.int32), s_k)
    want = {U: (yk, zk), R: (0.0, NONE), L: (yi, zi)}[expected]
    assert (y[0], z[0]) == want


def test_equal_bids_go_to_the_lower_index():
    """Rule 1 with equal bids: a sender with a lower index than the receiver takes the task."""
    s = np.zeros(4, dtype=np.int64)
    assert decide_one(2, 1, 5.0, 2, 5.0, 1, s, s) == U  # receiver 2 thinks itself, sender 1 ties: 1 wins
    assert decide_one(1, 2, 5.0, 1, 5.0, 2, s, s) == L


def test_timestamps_merge_elementwise():
    """After a message the receiver holds the newest stamp of every agent (eq. 5)."""
    y, z = np.zeros(1), np.full(1, NONE, np.int32)
    s_i = np.array([7, 1, 4, 0], dtype=np.int64)
    s_k = np.array([3, 6, 2, 9], dtype=np.int64)
    apply_message(I, y, z, s_i, K, np.zeros(1), np.full(1, NONE, np.int32), s_k)
    assert s_i.tolist() == [7, 6, 4, 9]


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_vectorised_table_equals_scalar_rules(data):
    """On random views of 4 agents x 40 tasks the vectorised table matches the row-by-row rules."""
    n_tasks = 40
    agents = st.integers(-1, 3)
    zi = np.array(data.draw(st.lists(agents, min_size=n_tasks, max_size=n_tasks)), dtype=np.int32)
    zk = np.array(data.draw(st.lists(agents, min_size=n_tasks, max_size=n_tasks)), dtype=np.int32)
    bids = st.sampled_from([0.0, 1.0, 2.0, 3.5])
    yi = np.array(data.draw(st.lists(bids, min_size=n_tasks, max_size=n_tasks)))
    yk = np.array(data.draw(st.lists(bids, min_size=n_tasks, max_size=n_tasks)))
    clocks = st.lists(st.integers(0, 3), min_size=4, max_size=4)
    s_i = np.array(data.draw(clocks), dtype=np.int64)
    s_k = np.array(data.draw(clocks), dtype=np.int64)
    vec = decide(I, K, yi, zi, s_i, yk, zk, s_k)
    ref = [decide_one(I, K, float(yi[j]), int(zi[j]), float(yk[j]), int(zk[j]), s_i, s_k) for j in range(n_tasks)]
    assert vec.tolist() == [int(a) for a in ref]


def test_outbid_task_releases_every_later_task():
    """Losing the 2nd task of a bundle (0, 2, 4, 5) resets 4 and 5 (still held) and cuts the bundle there."""
    y = np.array([9.0, 0, 7.0, 0, 6.0, 5.0])
    z = np.array([I, NONE, M, NONE, I, I], dtype=np.int32)  # task 2 was taken by m
    cut = release_outbid(I, y, z, [0, 2, 4, 5])
    assert cut == 1
    assert z.tolist() == [I, NONE, M, NONE, NONE, NONE]
    assert y.tolist() == [9.0, 0, 7.0, 0, 0, 0]


def test_release_leaves_later_tasks_taken_by_others():
    """A later bundle task that another agent already took keeps that agent's bid."""
    y = np.array([9.0, 7.0, 6.0])
    z = np.array([K, I, N], dtype=np.int32)
    assert release_outbid(I, y, z, [0, 1, 2]) == 0
    assert z.tolist() == [K, NONE, N] and y.tolist() == [9.0, 0.0, 6.0]
