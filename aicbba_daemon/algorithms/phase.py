"""One agent's side of the improvement phase, as a session would run it over a network.

:class:`PhaseAgent` holds the agreed paths of every agent (from their plans) and the round; each
round it makes its bid (:meth:`PhaseAgent.bid`, a plain dict for the wire), takes the others'
(:meth:`PhaseAgent.receive`, which verifies each against the shared paths) and, once it holds
one bid (or none) from every agent, advances (:meth:`PhaseAgent.advance`): the same
:func:`.improve.resolve` everywhere, so every agent computes the same next paths without a
further exchange. Its bid is the in-process driver's (:func:`.improve.memo_bid`: kept while
nothing it reads changed), so :func:`.improve.improve_paths` makes exactly the same rounds, and
with ``incremental=False`` (every bid recomputed) too (tests hold both).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..core.model import Problem
from ..core.scoring import path_problems, path_score
from .improve import MARGIN, apply_moves, memo_bid, resequence_all, resolve
from .memo import BidMemo
from .moves import Move
from .view import ViewMemo, view

#: Up to this many agents x tasks an agent keeps every holder's refill table between rounds
#: (``refill.py``: about ``8 k`` bytes per agent and task, for paths of ``k`` tasks).
KEEP_REFILLS = 50_000


def to_wire(move: Move | None) -> dict[str, Any] | None:
    """A bid as plain data (msgpack/JSON): kind, gain, tasks and every touched agent's new path."""
    if move is None:
        return None
    return {
        "kind": move.kind,
        "gain": move.gain,
        "tasks": list(move.tasks),
        "changes": [[a, list(p)] for a, p in move.changes()],
    }


def from_wire(doc: dict[str, Any] | None) -> Move | None:
    """The :class:`Move` of :func:`to_wire`'s document."""
    if doc is None:
        return None
    (agent, path), *rest = [(int(a), tuple(int(t) for t in p)) for a, p in doc["changes"]]
    return Move(
        str(doc["kind"]), agent, tuple(int(t) for t in doc["tasks"]), float(doc["gain"]), path, more=tuple(rest)
    )


def verify(problem: Problem, paths: Sequence[Sequence[int]], move: Move, margin: float = MARGIN) -> bool:
    """Whether ``move`` is a bid every agent may accept on ``paths``: its agents are distinct, its
    new paths feasible, it moves tasks only among its agents and the pool, and it gains what it
    claims (more than ``margin``)."""
    changes = move.changes()
    agents = [a for a, _ in changes]
    if len(set(agents)) != len(agents) or not all(0 <= a < problem.n_agents for a in agents):
        return False
    new = [t for _, p in changes for t in p]
    if len(set(new)) != len(new) or not all(0 <= t < problem.n_tasks for t in new):
        return False
    held_elsewhere = {t for i, p in enumerate(paths) if i not in agents for t in p}
    if held_elsewhere.intersection(new) or any(path_problems(problem, a, p) for a, p in changes):
        return False
    gain = sum(path_score(problem, a, p) - path_score(problem, a, paths[a]) for a, p in changes)
    return gain > margin and abs(gain - move.gain) <= 1e-6 * max(1.0, abs(gain))


class PhaseAgent:
    """Agent ``index``'s improvement phase from the agreed ``paths`` of every agent."""

    def __init__(self, problem: Problem, index: int, paths: Sequence[Sequence[int]], margin: float = MARGIN) -> None:
        self.problem, self.index, self.margin = problem, index, margin
        self.paths, _ = resequence_all(problem, paths, range(problem.n_agents))
        self.round = 1
        self.done = False
        self.bids: dict[int, Move | None] = {}
        keep = problem.n_agents * problem.n_tasks <= KEEP_REFILLS
        self.memo = BidMemo(view=ViewMemo(keep_refills=keep))

    def bid(self) -> dict[str, Any]:
        """This round's message: the round, the sender and its bid (or None): :func:`.improve.propose`'s,
        kept while nothing it reads changed (the in-process driver's :func:`.improve.memo_bid`)."""
        known = view(self.problem, self.paths, self.memo.view)
        move = memo_bid(self.memo, self.problem, self.paths, self.index, known, self.margin)
        self.bids[self.index] = move
        return {"round": self.round, "agent": self.index, "bid": to_wire(move)}

    def receive(self, msg: dict[str, Any]) -> bool:
        """Take another agent's message of this round; a bid that fails :func:`verify` counts as
        none (verified in :meth:`advance`, only if it is about to be accepted). Returns whether
        the message was for this round."""
        if msg["round"] != self.round or self.done:
            return False
        move = from_wire(msg["bid"])
        self.bids[int(msg["agent"])] = move if move is not None and move.agent == msg["agent"] else None
        return True

    def ready(self, live: Sequence[int] | None = None) -> bool:
        """Whether every (live) agent's bid of this round is in."""
        return all(a in self.bids for a in (range(self.problem.n_agents) if live is None else live))

    def advance(self) -> list[Move]:
        """Resolve this round's bids, apply them and move to the next round (or end the phase)."""
        own = self.bids.get(self.index)

        def check(move: Move) -> bool:  # this agent's own bid needs no verifying
            return move is own or verify(self.problem, self.paths, move, self.margin)

        accepted = resolve(list(self.bids.values()), check)
        if accepted:
            self.paths = apply_moves(self.paths, accepted)
            touched = sorted({a for m in accepted for a, _ in m.changes()})
            self.paths, _ = resequence_all(self.problem, self.paths, touched)
        else:
            self.done = True
        self.round += 1
        self.bids = {}
        return accepted
