"""The one test reference of SGA, and the mark of the tests that need the C kernel.

``reference_sga`` is SGA by the book: at every step it recomputes every agent's whole detour
matrix and picks the best (agent, task) pair by a plain scan, with the engine's arithmetic (the
same float operations in the same order), so every kernel must assign the very same paths,
ties included. Imported by the tests of this folder (pytest puts it on ``sys.path``).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from aicbba_daemon.algorithms import sga
from aicbba_daemon.core.heuristics import bid_scores
from aicbba_daemon.core.model import Problem

#: Where CI runs (``CI=true``), a C kernel that did not build fails these tests instead of skipping them.
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
C_MISSING = "the C kernel (_sga.c) did not build here: pip install -e . needs a C compiler and the Python headers"
needs_c = pytest.mark.skipif(sga.NATIVE is None and not IN_CI, reason=C_MISSING)


def _detours(p: Problem, i: int, path: list[int]) -> np.ndarray:
    """(len(path)+1, M): row n is the extra distance of visiting each task between stops n-1 and n."""
    out = []
    for n in range(len(path) + 1):
        from_prev = p.dist_st[i] if n == 0 else p.dist_tt[path[n - 1]]
        if n < len(path):
            direct = p.dist_st[i, path[n]] if n == 0 else p.dist_tt[path[n - 1], path[n]]
            out.append(from_prev + p.dist_tt[path[n]] - float(direct))
        elif p.has_end[i]:
            direct = p.dist_se[i] if n == 0 else p.dist_te[i, path[n - 1]]
            out.append(from_prev + p.dist_te[i] - float(direct))
        else:
            out.append(from_prev.copy())
    return np.array(out)


def reference_sga(p: Problem, heuristic: str) -> list[list[int]]:
    """SGA by the book: every step scans every agent's scores, recomputed from its whole path."""
    paths: list[list[int]] = [[] for _ in range(p.n_agents)]
    length = [float(d) for d in p.dist_se]
    free = np.ones(p.n_tasks, dtype=bool)
    while p.n_tasks:
        best = (0.0, -1, -1, -1)
        for i, path in enumerate(paths):
            if len(path) >= p.capacity[i]:
                continue
            det = _detours(p, i, path)
            d_energy = det.min(axis=0) * float(p.epd[i])
            left = float(p.energy[i]) - float(p.epd[i]) * length[i]
            ok = free & p.eligible[i] & (d_energy <= left if np.isfinite(p.energy[i]) else True)
            c = bid_scores(heuristic, p.reward, d_energy, left)
            for j in np.flatnonzero(ok):
                if c[j] > best[0]:  # strict: the lowest agent, then task, keeps a tie
                    best = (float(c[j]), i, int(j), int(det[:, j].argmin()))
        _, i, j, pos = best
        if i < 0:
            return paths
        length[i] += float(_detours(p, i, paths[i])[pos, j])
        paths[i].insert(pos, j)
        free[j] = False
    return paths
