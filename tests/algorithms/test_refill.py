"""The holders' refills (aicbba_daemon.algorithms.refill): what each holder gains by inserting one
pool task in the place of each of its tasks, against a brute force over every place; kept from
round to round as the pool changes, the same numbers as computed afresh; the own-path tables
(legs.Own) the same as the functions they keep."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from allocations import random_allocation  # tests/algorithms is on sys.path (pytest prepend)

from aicbba_daemon.algorithms.legs import Own, detours, insertion, owners, saved, without
from aicbba_daemon.algorithms.refill import Refill, refills
from aicbba_daemon.core.generate import generate
from aicbba_daemon.core.model import Problem
from aicbba_daemon.core.scoring import path_problems, path_score


def _skewed(problem: Problem, seed: int) -> Problem:
    """``problem`` with asymmetric task distances (none that positions give)."""
    m = problem.n_tasks
    skew = np.random.default_rng(seed).uniform(0, 1, (m, m))
    return dataclasses.replace(problem, dist_tt=problem.dist_tt + skew * (1 - np.eye(m)))


def _brute(problem: Problem, paths: list[list[int]]) -> np.ndarray:
    """Per task, its holder's best gain of putting one pool task anywhere once the task is gone."""
    owner = owners(problem, paths)
    best = np.zeros(problem.n_tasks)
    for h, path in enumerate(paths):
        for t in path:
            rest = [x for x in path if x != t]
            base = path_score(problem, h, rest)
            for c in np.flatnonzero((owner < 0) & problem.eligible[h]):
                for at in range(len(rest) + 1):
                    new = [*rest[:at], int(c), *rest[at:]]
                    if not path_problems(problem, h, new):
                        best[t] = max(best[t], path_score(problem, h, new) - base)
    return best


@pytest.mark.parametrize("family", ["uniform", "depot", "hetero", "tight"])
@pytest.mark.parametrize("symmetric", [True, False])
def test_refills_are_the_best_gain_of_any_place(family: str, symmetric: bool) -> None:
    p = generate(family, 3, 14, seed=5).problem
    p = p if symmetric else _skewed(p, 1)
    paths = random_allocation(p, np.random.default_rng(2), skip=0.4)
    gain, task = refills(p, paths, owners(p, paths))
    assert np.allclose(gain, _brute(p, paths), atol=1e-9)
    owner = owners(p, paths)
    for j in np.flatnonzero(gain > 0):  # the task it names is in the pool and the holder may do it
        assert owner[task[j]] < 0 and p.eligible[owner[j], task[j]]


@pytest.mark.parametrize("symmetric", [True, False])
def test_refills_kept_as_the_pool_changes_equal_those_computed_afresh(symmetric: bool) -> None:
    p = generate("hetero", 4, 30, seed=9).problem
    p = p if symmetric else _skewed(p, 3)
    rng = np.random.default_rng(4)
    paths = random_allocation(p, rng, skip=0.5)
    memo: dict[int, Refill] = {}
    for _ in range(12):  # tasks leave and join the pool, paths change
        kept = refills(p, paths, owners(p, paths), memo)
        fresh = refills(p, paths, owners(p, paths))
        assert all(np.array_equal(a, b) for a, b in zip(kept, fresh))
        h = int(rng.integers(p.n_agents))
        if paths[h] and rng.random() < 0.5:
            paths[h].pop(int(rng.integers(len(paths[h]))))
        else:
            owner = owners(p, paths)
            pool = [int(j) for j in np.flatnonzero(owner < 0) if not path_problems(p, h, [*paths[h], int(j)])]
            if pool:
                paths[h].append(pool[int(rng.integers(len(pool)))])


def test_the_own_path_tables_equal_the_functions_they_keep() -> None:
    p = _skewed(generate("uniform", 2, 16, seed=1).problem, 0)
    path = [3, 9, 1, 12]
    own = Own(p, 1, path)
    raw = detours(p, 1, path)
    assert np.array_equal(own.raw, raw)
    for a, b in zip(own.first(), insertion(p, 1, path, raw)):
        assert np.array_equal(a, b)
    assert np.array_equal(own.saved(), saved(p, 1, path))
    for cand in (np.array([0, 5]), np.array([5, 7, 15]), np.arange(16)):  # columns computed once, in pieces
        for a, b in zip(own.without(cand), without(p, 1, path, raw[:, cand], cand)):
            assert np.array_equal(a, b)
