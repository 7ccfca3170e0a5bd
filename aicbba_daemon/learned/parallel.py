"""Ordered parallel map over worker processes, safe to call from a threaded process.

Pools start their workers with ``forkserver`` (``spawn`` where that is missing), never with a
plain ``fork``: forking a process that runs threads (a Zenoh session, a test runner's helpers)
can copy a held lock into the child and hang it.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

START_METHOD = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops the pool (no traceback from every worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def imap(
    fn: Callable[[T], R],
    items: Iterable[T],
    workers: int | None = None,
    chunksize: int = 4,
    progress: Callable[[int], None] | None = None,
) -> Iterator[R]:
    """Yield ``fn(item)`` in order, over ``workers`` processes (default: all cores; 1 = inline).

    ``fn`` must be importable (a module-level function) for the workers to find it.
    """
    workers = workers or os.cpu_count() or 1
    if workers <= 1:
        for item in items:
            yield fn(item)
            if progress:
                progress(1)
        return
    with mp.get_context(START_METHOD).Pool(workers, initializer=_ignore_sigint) as pool:
        for out in pool.imap(fn, items, chunksize=chunksize):
            yield out
            if progress:
                progress(1)
