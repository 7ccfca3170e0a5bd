"""An exact memo of the improvement phase's bids (``improve.py``): an agent bids again only when
something its bid reads has changed.

Agent ``i``'s bid (:func:`.improve.propose`) is a function of a few things only:

- its own path, which fixes its neighbourhood (:func:`.view.nearest`, the tasks it may take);
- the paths of the holders of those tasks (their blocks, cuts, holding values, lengths);
- which agents are idle (a tail exchange may hand a tail to any of them);
- which of its neighbourhood's tasks are in the pool, and the holders' refills for them;
- which tasks of the pool its insertion chains could have inserted: every task an insertion
  step found a finite detour for (``seen``; an insertion chain from the same path reads only
  these, so while the pool holds the same of them the chain is the same).

:class:`BidMemo` keeps each agent's last bid with that key; :func:`bid` returns it when the key is
the same, else proposes afresh. So the in-process driver makes exactly the rounds it makes
without the memo (a property test holds this), at the cost of the agents whose inputs changed;
a daemon's :class:`.phase.PhaseAgent` bids through the same memo. It also keeps each agent's
own-path tables (:class:`.legs.Own`) while its path is the same.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.model import Problem
from .legs import Own
from .moves import Move
from .view import View, ViewMemo, nearest

Key = tuple[object, ...]
#: ``(problem, paths, i, view, margin, near, seen, own) -> bid``: :func:`.improve.propose` with the
#: neighbourhood and the path's tables (:class:`.legs.Own`) given, and ``seen`` to fill.
Proposer = Callable[[Problem, Sequence[Sequence[int]], int, View, float, np.ndarray, np.ndarray, Own], "Move | None"]


@dataclass
class BidMemo:
    """Each agent's neighbourhood and its path's tables (by path), its last bid (by key), the
    :class:`.view.ViewMemo`, and the round's paths as tuples (while ``paths`` is the same object),
    each with a version: a number new whenever that agent's path changed."""

    view: ViewMemo = field(default_factory=ViewMemo)
    near: dict[int, tuple[tuple[int, ...], np.ndarray, Own]] = field(default_factory=dict)
    last: dict[int, tuple[Key, Move | None, np.ndarray]] = field(default_factory=dict)
    hits: int = 0
    misses: int = 0
    paths: object = None
    tuples: list[tuple[int, ...]] = field(default_factory=list)
    versions: list[int] = field(default_factory=list)
    made: int = 0  # versions made so far
    idle: tuple[int, ...] = ()


def neighbourhood(memo: BidMemo, problem: Problem, i: int, path: Sequence[int], count: int) -> tuple[np.ndarray, Own]:
    """:func:`.view.nearest` of agent ``i``'s path and the path's :class:`.legs.Own` tables, kept
    while the path is the same."""
    key = tuple(path)
    last = memo.near.get(i)
    if last is None or last[0] != key:
        own = Own(problem, i, key)
        last = (key, nearest(problem, i, key, count, own.raw), own)
        memo.near[i] = last
    return last[1], last[2]


def _shared(memo: BidMemo, paths: Sequence[Sequence[int]]) -> None:
    """The round's paths as tuples and its idle agents, once per ``paths`` object."""
    if memo.paths is not paths:
        old, memo.paths, memo.tuples = memo.tuples, paths, [tuple(p) for p in paths]
        for h, path in enumerate(memo.tuples):
            if h >= len(old) or old[h] != path:
                if h >= len(memo.versions):
                    memo.versions.append(0)
                memo.made += 1
                memo.versions[h] = memo.made
        memo.idle = tuple(h for h, p in enumerate(memo.tuples) if not p)


def _key(memo: BidMemo, i: int, known: View, near: np.ndarray, seen: np.ndarray) -> Key:
    held = known.owner[near]
    holders = np.flatnonzero(np.bincount(held[held >= 0], minlength=len(memo.tuples)))
    holders = holders[holders != i]
    return (
        memo.versions[i],
        tuple(memo.versions[h] for h in holders.tolist()),  # a version names its agent and path
        memo.idle,
        ((known.owner < 0) & (near | seen)).tobytes(),
        known.refill[near].tobytes(),
        known.refill_with[near].tobytes(),
    )


def bid(
    memo: BidMemo,
    problem: Problem,
    paths: Sequence[Sequence[int]],
    i: int,
    known: View,
    margin: float,
    count: int,
    propose: Proposer,
) -> Move | None:
    """Agent ``i``'s bid: the last one when nothing it reads changed, else ``propose``'s."""
    _shared(memo, paths)
    near, own = neighbourhood(memo, problem, i, paths[i], count)
    last = memo.last.get(i)
    if last is not None and _key(memo, i, known, near, last[2]) == last[0]:
        memo.hits += 1
        return last[1]
    memo.misses += 1
    seen = np.zeros(problem.n_tasks, dtype=bool)
    move = propose(problem, paths, i, known, margin, near, seen, own)
    memo.last[i] = (_key(memo, i, known, near, seen), move, seen)
    return move
