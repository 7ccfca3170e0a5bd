"""One agent's rounds of the improvement phase over a lossy network, pure (docs/protocol.md,
"The improvement phase").

A :class:`PhaseRound` runs one agent's :class:`Improver` (``algorithms/phase.py``'s
``PhaseAgent``, built by the caller's ``make``: this layer does not import the algorithms) and
adds what a network needs: which message to (re-)send and when, the bids of a round kept until
that round comes, a round timeout, and one rule that makes every agent end on the same paths.

- Round 0 gathers the agreed paths: the agreed winners say which tasks each agent holds, not
  in which order, so every message carries its sender's agreed ``path``; once every live
  agent's is in, ``make(paths)`` builds the improver and round 1 begins.
- A message (:meth:`PhaseRound.message`) carries the phase's ``key`` (the agreed state and live
  set it started from: agents that started from another never mix), the sender's round, its
  bids of its last two rounds (the agents' rounds differ by at most one: an agent advances only
  once it holds everyone's bid of its round) and, once it ended, its final round.
- An agent re-sends its message every ``resend_s`` until it advances (a lost message costs one
  resend), and after it ended for as long as the caller says some live agent may still lack it
  (``waiting`` of :meth:`PhaseRound.due`).
- The phase ends in the first round without an accepted bid; or, when some message of a round
  does not come within ``round_timeout_s``, with the paths at the start of that round (the last
  paths every agent computed alike; round 0: none, the agreed state stays). Every agent keeps
  the paths at the start of each round it reached and ends at the **smallest final round it
  hears**: one that timed out in round ``f`` while others went on makes them all go back to
  round ``f``'s paths.

No I/O, no clock reads: the caller hands messages and ``now`` in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

__all__ = ["Improver", "PhaseRound"]


class Improver(Protocol):
    """One agent's improvement phase (``algorithms/phase.py``, ``PhaseAgent``)."""

    index: int
    round: int
    done: bool
    paths: list[list[int]]
    bids: dict[int, Any]  # this round's bids in so far, by agent

    def bid(self) -> dict[str, Any]: ...
    def receive(self, msg: dict[str, Any]) -> bool: ...
    def ready(self, live: Sequence[int] | None = None) -> bool: ...
    def advance(self) -> list[Any]: ...


class PhaseRound:
    """Agent ``index``'s phase from the state ``key`` names, among the ``live`` agents, from its
    agreed ``path``; ``make(paths)`` (one path per agent of the mission, ``n_agents``) builds its
    improver once every live agent's agreed path is in."""

    def __init__(
        self,
        index: int,
        n_agents: int,
        key: str,
        live: Sequence[int],
        path: Sequence[int],
        make: Callable[[list[list[int]]], Improver],
        now: float,
        *,
        resend_s: float,
        round_timeout_s: float,
    ) -> None:
        self.index, self.n_agents, self.key, self.live = index, n_agents, key, tuple(sorted(live))
        self.path, self.make = [int(j) for j in path], make
        self.resend_s, self.round_timeout_s = resend_s, round_timeout_s
        self.agent: Improver | None = None
        self.agreed: dict[int, list[int]] = {index: self.path}  # the agreed paths heard (round 0)
        self.history: dict[int, list[list[int]]] = {}  # the paths at the start of each round reached
        self.mine: dict[int, dict[str, Any]] = {}  # this agent's bid of each round
        self.latest: dict[int, dict[str, Any]] = {}  # each other agent's newest message
        self.least: int | None = None  # the smallest final round heard
        self.final: int | None = None
        self.timed_out = False
        self.round_since = self.next_send = now
        self.sent = 0
        self.moves: dict[str, int] = {}  # the moves accepted so far, by kind
        self.tally: dict[int, dict[str, int]] = {}  # the moves accepted before each round reached

    @property
    def round(self) -> int:
        """The current round (0 while the agreed paths are gathered)."""
        return self.agent.round if self.agent is not None else 0

    @property
    def done(self) -> bool:
        """Whether this agent ended the phase (it may still go back to a smaller final round)."""
        return self.final is not None

    @property
    def paths(self) -> list[list[int]] | None:
        """The final paths once done (None: ended in round 0, the agreed state stays)."""
        return None if not self.final else self.history[self.final]

    @property
    def final_moves(self) -> dict[str, int]:
        """The moves, by kind, that the final paths hold (none when it ended in round 0)."""
        return dict(self.tally[self.final]) if self.final else {}

    @property
    def start_paths(self) -> list[list[int]]:
        """The agreed paths the phase started from (every live agent's; the others hold none)."""
        return [self.agreed.get(k, []) for k in range(self.n_agents)]

    def message(self, now: float) -> dict[str, Any]:
        """This agent's message now (its resend is due ``resend_s`` later)."""
        top = self.final if self.final is not None else self.round
        bids = [self.mine[r] for r in (top - 1, top) if r in self.mine]
        self.next_send = now + self.resend_s
        self.sent += 1
        return {
            "key": self.key,
            "agent": self.index,
            "round": top,
            "bids": bids,
            "final": self.final,
            "path": self.path,
        }

    def due(self, now: float, waiting: bool = True) -> bool:
        """Whether a message is due: while in the phase, on news or every ``resend_s``; once
        ended, likewise while ``waiting`` (some live agent may still lack what it ended with)."""
        return now >= self.next_send and (self.final is None or waiting)

    def receive(self, msg: dict[str, Any], now: float) -> bool:
        """Take another agent's message (its path is the caller's to check first: the tasks the
        agreed winners give it); whether it belongs to this phase."""
        k = msg.get("agent")
        if msg.get("key") != self.key or k not in self.live or k == self.index:
            return False
        self.agreed.setdefault(k, [int(j) for j in msg["path"]])
        old = self.latest.get(k)
        if old is None or msg["round"] >= old["round"]:
            self.latest[k] = msg
        f = msg["final"]
        if f is not None and (self.least is None or f < self.least):
            self.least = f
        self.work(now)
        return True

    def _begin(self, now: float) -> bool:
        if not all(k in self.agreed for k in self.live):
            return False
        self.agent = agent = self.make(self.start_paths)
        self.history[agent.round] = [list(p) for p in agent.paths]
        self.tally[agent.round] = {}
        self.mine[agent.round] = agent.bid()
        self.round_since = self.next_send = now
        return True

    def work(self, now: float) -> None:
        """Advance while every live agent's bid of the round is in; end the phase on the round
        timeout, or on the smallest final round heard."""
        while self.final is None and (self.agent is not None or self._begin(now)):
            agent = self.agent
            assert agent is not None
            r = agent.round
            for msg in self.latest.values():
                for bid in msg["bids"]:
                    if bid["round"] == r and bid["agent"] not in agent.bids:
                        agent.receive(bid)
            if not agent.ready(self.live):
                break
            for move in agent.advance():
                self.moves[move.kind] = self.moves.get(move.kind, 0) + 1
            if agent.done:
                self.final = r
            else:
                self.history[agent.round] = [list(p) for p in agent.paths]
                self.tally[agent.round] = dict(self.moves)
                self.mine[agent.round] = agent.bid()
            self.round_since = self.next_send = now
        if self.final is None and now - self.round_since > self.round_timeout_s:
            self.final, self.timed_out, self.next_send = self.round, True, now
        least = self.least  # another agent ended there: so does this one (it reached that round too)
        if least is not None and (least == 0 or least in self.history) and (self.final is None or least < self.final):
            self.final, self.next_send = least, now

    def next_deadline(self) -> float:
        """When :meth:`work` or :meth:`due` next has something to do."""
        if self.final is None:
            return min(self.next_send, self.round_since + self.round_timeout_s)
        return self.next_send
