"""The improvement phase after consensus: agents improve the agreed allocation, one bid at a time.

Pure functions on a :class:`~aicbba_daemon.core.model.Problem` and the agreed paths (one list of
task indices per agent), so the in-process driver (:func:`improve_paths`) and a daemon session
can run the same code (docs/algorithms.md, "The improvement phase"). Each round:

1. every agent re-sequences its own path (:func:`.route.resequence`: shorter, so still feasible,
   never a lower score) — local, no message needed;
2. every agent derives the same :func:`.moves.view` of the agreed paths: owners, each task's
   **holding value** (how much its holder's path score drops without it; 0 when unassigned),
   the holders' refills from the pool, path lengths;
3. every agent makes at most one bid (:func:`propose`), the best of the kinds in ``BIDS``
   (``moves.py``, ``exchange.py``: release, segment relocation, swap, replacement, tail exchange,
   insertion chain, gathering), each carrying the exact new paths and its exact gain in team score;
4. every agent resolves the broadcast bids by the same rule (:func:`resolve`): by gain (ties to
   the lower agent index), a bid is accepted unless an accepted one already involves one of its
   agents or its tasks. Accepted bids touch disjoint agents, so each raises the team score by
   exactly its gain: the allocation stays conflict-free and feasible and its score rises.

The phase ends in the first round without an accepted bid (every agent found no improving move).
Message count: each round every agent broadcasts its bid (or none) to the ``N - 1`` others,
``N (N - 1)`` messages on a full graph, as the simulator counts a broadcast.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.model import Problem
from ..core.scoring import ENERGY_RTOL, evaluate, path_length
from .exchange import replace, swap
from .legs import Own
from .memo import BidMemo
from .memo import bid as bid_of
from .moves import Move, chain, cross, gather, release, relocation, tails
from .route import resequence
from .view import Scope, View, nearest, view

#: Default least gain of a move (score units): a relocation must beat the holder by this much.
MARGIN = 1e-6
#: Move kinds, as results report them.
KINDS = ("resequence", "release", "relocate", "swap", "cross", "replace", "tails", "insert", "gather")


@dataclass
class Improvement:
    """What the phase did: the final paths, the scores before and after, its cost."""

    paths: list[list[int]]
    score_before: float
    score_after: float
    rounds: int = 0
    messages: int = 0
    moves: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))

    def metrics(self) -> dict[str, object]:
        """The ``metrics.improve`` section of a result (docs/formats.md)."""
        return {
            "score_before": self.score_before,
            "score_after": self.score_after,
            "rounds": self.rounds,
            "messages_sent": self.messages,
            "moves": dict(self.moves),
        }


#: One kind of bid: ``(problem, paths, agent, view, margin, scope) -> Move | None``.
Bid = Callable[[Problem, Sequence[Sequence[int]], int, View, float, Scope], "Move | None"]
#: How many of the tasks nearest to its route an agent's pair bids consider.
NEAR = 30
#: The bids an agent considers, in the order ties between equal gains are broken.
BIDS: tuple[Bid, ...] = (release, relocation, swap, cross, replace, tails, chain, gather)
#: The bids that involve another agent.
PAIR_BIDS: tuple[Bid, ...] = (relocation, swap, cross, replace, tails, gather)


def propose(
    problem: Problem,
    paths: Sequence[Sequence[int]],
    i: int,
    known: View | None = None,
    margin: float = MARGIN,
    partners: np.ndarray | None = None,
) -> Move | None:
    """Agent ``i``'s best bid on the agreed ``paths`` (docs/algorithms.md, "The improvement
    phase"), or None. ``known`` (:func:`.moves.view`) is what every agent derives from the agreed
    paths: owners, holding values, path lengths; computed here when not given. ``partners`` (a
    mask over agents) limits the bids to those with these agents (no pool or solo bid)."""
    if not problem.n_tasks:
        return None
    known = view(problem, paths) if known is None else known
    own = Own(problem, i, paths[i])
    near = nearest(problem, i, paths[i], NEAR, own.raw)
    if partners is None:
        scope = Scope(near, np.ones(problem.n_agents, dtype=bool), raw=own.raw, own=own)
        return _best(problem, paths, i, known, margin, scope, BIDS)
    held = known.owner >= 0
    scope = Scope(near & held & partners[np.maximum(known.owner, 0)], partners, raw=own.raw, own=own)
    return _best(problem, paths, i, known, margin, scope, PAIR_BIDS)


def _full(
    problem: Problem,
    paths: Sequence[Sequence[int]],
    i: int,
    known: View,
    margin: float,
    near: np.ndarray,
    seen: np.ndarray,
    own: Own,
) -> Move | None:
    """:func:`propose` with the neighbourhood and the path's tables given, filling ``seen``
    (:mod:`.memo`)."""
    if not problem.n_tasks:
        return None
    scope = Scope(near, np.ones(problem.n_agents, dtype=bool), seen, own.raw, own)
    return _best(problem, paths, i, known, margin, scope, BIDS)


def memo_bid(
    memo: BidMemo, problem: Problem, paths: Sequence[Sequence[int]], i: int, known: View, margin: float
) -> Move | None:
    """Agent ``i``'s bid, as :func:`propose` makes it, kept in ``memo`` while nothing it reads
    changed (:mod:`.memo`); ``known``: the view of ``paths`` (with ``memo.view``)."""
    return bid_of(memo, problem, paths, i, known, margin, NEAR, _full)


def _best(
    problem: Problem,
    paths: Sequence[Sequence[int]],
    i: int,
    known: View,
    margin: float,
    scope: Scope,
    kinds: Sequence[Bid],
) -> Move | None:
    bids = [m for m in (bid(problem, paths, i, known, margin, scope) for bid in kinds) if m is not None]
    # the feasible bid of the highest gain, ties to the earlier kind: a stable sort by gain, and
    # only the bids down to the first feasible one checked
    return next((m for m in sorted(bids, key=lambda m: -m.gain) if _feasible(problem, m)), None)


def _feasible(problem: Problem, move: Move) -> bool:
    """Whether every path of ``move`` is feasible: what ``path_problems`` finds empty."""
    for a, path in move.changes():
        p = np.asarray(path, dtype=np.int64)
        if len(p) > problem.capacity[a] or not problem.eligible[a, p].all():
            return False
        if problem.epd[a] * path_length(problem, a, path) > problem.energy[a] * (1 + ENERGY_RTOL) + 1e-9:
            return False
    return True


def resolve(bids: Sequence[Move | None], check: Callable[[Move], bool] | None = None) -> list[Move]:
    """The bids every agent accepts, by the same rule everywhere: by gain (ties to the lower agent
    index), each accepted unless an accepted bid already involves its bidder, holder or tasks.

    ``check`` (a received bid's verification) is asked only of a bid about to be accepted; one it
    refuses counts as none. The same bids are accepted as when every refused bid was dropped
    first: a bid that is not accepted changes nothing for the bids after it."""
    busy: set[int] = set()
    taken: set[int] = set()
    accepted = []
    for move in sorted((m for m in bids if m is not None), key=lambda m: (-m.gain, m.agent)):
        agents = {a for a, _ in move.changes()}
        if agents & busy or taken.intersection(move.tasks):
            continue
        if check is not None and not check(move):
            continue
        busy |= agents
        taken.update(move.tasks)
        accepted.append(move)
    return accepted


def apply_moves(paths: Sequence[Sequence[int]], moves: Sequence[Move]) -> list[list[int]]:
    """The paths after the accepted ``moves`` (which involve disjoint agents)."""
    out = [list(p) for p in paths]
    for move in moves:
        for a, p in move.changes():
            out[a] = list(p)
    return out


def resequence_all(
    problem: Problem, paths: Sequence[Sequence[int]], agents: Sequence[int]
) -> tuple[list[list[int]], int]:
    """``paths`` with the given agents' paths re-sequenced, and how many of them got shorter."""
    out = [list(p) for p in paths]
    shorter = 0
    for i in agents:
        new = resequence(problem, i, out[i])
        if path_length(problem, i, new) < path_length(problem, i, out[i]) - 1e-9:
            out[i], shorter = new, shorter + 1
    return out, shorter


def improve_paths(
    problem: Problem,
    paths: Sequence[Sequence[int]],
    *,
    margin: float = MARGIN,
    max_rounds: int | None = None,
    incremental: bool = True,
) -> Improvement:
    """Run the phase from the agreed ``paths`` until no agent finds an improving move.

    Parameters
    ----------
    problem : Problem
        The scenario's arrays.
    paths : sequence of sequences of int
        The agreed allocation: feasible and conflict-free (each task in at most one path).
    margin : float
        Least gain of an accepted move (> 0, so the phase ends).
    max_rounds : int, optional
        A cap on the rounds (default: none; the score rises every round, so the phase ends).
    incremental : bool
        Keep an agent's last bid while nothing it reads changed (:mod:`.memo`: the same rounds);
        False: every agent recomputes every bid, as :class:`.phase.PhaseAgent` does.

    Returns
    -------
    Improvement
        The improved paths (feasible, conflict-free, score never lower) and the phase's figures.
    """
    if not margin > 0:
        raise ValueError(f"margin: must be positive (got {margin})")
    n = problem.n_agents
    before = evaluate(problem, paths).score
    current, shorter = resequence_all(problem, paths, range(n))
    out = Improvement(current, before, before)
    out.moves["resequence"] += shorter
    memo = BidMemo()
    while max_rounds is None or out.rounds < max_rounds:
        out.rounds += 1
        out.messages += n * (n - 1)
        known = view(problem, current, memo.view)
        if incremental:
            bids = [memo_bid(memo, problem, current, i, known, margin) for i in range(n)]
        else:
            bids = [propose(problem, current, i, known, margin) for i in range(n)]
        accepted = resolve(bids)
        if not accepted:
            break
        current = apply_moves(current, accepted)
        for move in accepted:
            out.moves[move.kind] += 1
        touched = sorted({a for m in accepted for a, _ in m.changes()})
        current, shorter = resequence_all(problem, current, touched)
        out.moves["resequence"] += shorter
    out.paths = current
    out.score_after = evaluate(problem, current).score
    return out
