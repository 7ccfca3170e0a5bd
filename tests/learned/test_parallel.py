"""The learned package's process pools: ordered, equal to the inline map, never plain fork."""

from __future__ import annotations

import threading

import numpy as np

from aicbba_daemon.core.generate import generate
from aicbba_daemon.learned.features import mission_graph, mission_graphs
from aicbba_daemon.learned.parallel import START_METHOD, imap


def test_pools_never_plain_fork() -> None:
    # A forked child of a process running threads (a Zenoh session, say) can inherit a held lock
    # and hang: this hung the test suite once, after the daemon tests.
    assert START_METHOD in ("forkserver", "spawn")


def test_parallel_featurising_equals_inline_while_a_thread_holds_a_lock() -> None:
    scns = [generate(("uniform", "tight", "depot")[k % 3], 3, 8 + k % 5, seed=k) for k in range(40)]
    lock, release = threading.Lock(), threading.Event()

    def hold() -> None:
        with lock:
            release.wait(60)

    t = threading.Thread(target=hold, daemon=True)
    t.start()
    try:
        par = mission_graphs(scns, workers=2)
    finally:
        release.set()
        t.join(5)
    ser = [mission_graph(s) for s in scns]
    for a, b in zip(par, ser):
        np.testing.assert_array_equal(a.g, b.g)
        np.testing.assert_array_equal(a.x, b.x)


def test_imap_inline_and_progress() -> None:
    seen = []
    assert list(imap(abs, [-3, 2, -1], workers=1, progress=seen.append)) == [3, 2, 1]
    assert seen == [1, 1, 1]
