"""The in-process network simulator: N agent sessions in synchronous rounds over a communication graph.

A :class:`Simulation` drives one :class:`~aicbba_daemon.session.session.AgentSession` per agent,
the daemon's own (releases, rejoins and the skipping of agreeing messages are its rules). Each
round every live agent steps on the messages that reached it, then broadcasts its state to its
neighbours. Every link delivery passes the seeded :class:`~aicbba_daemon.transport.faults.FaultInjector`
(drop, extra delay in rounds, duplicates); ``link_delay`` adds a fixed seeded delay per directed
link, so paths of different speeds reorder information as real networks do. Scheduled
:class:`~.events.Departure` s take agents out (and optionally back in): survivors stop hearing
them and release them, each at its own round. The run stops at convergence (after the last
scheduled event, every component of live agents holds the same winners and bids and no state
changed for D+1 rounds, D the live graph's diameter) or at a round cap, reported as not
converged. A disconnected graph is run per component until it is quiet and reported
(``connected: false``), never waited on forever.

Counting: ``messages_sent`` counts link transmissions (one broadcast to k neighbours is k
messages), ``bytes_sent`` their msgpack-encoded sizes, ``messages_dropped`` those the injector
dropped.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.cbba import AgentState, BidMessage, CbbaEngine
from ..core.model import Problem
from ..session.batch import step_sessions
from ..session.rules import Rules
from ..session.session import AgentSession
from ..transport.faults import FaultConfig, FaultInjector
from ..transport.topology import adjacency, components, diameter
from ..transport.wire import encode_bid
from .events import Departure, Schedule


@dataclass(frozen=True)
class SimConfig:
    """Network and stopping parameters of a simulated run (delays in rounds).

    ``link_delay``: each directed link gets a fixed extra delay U{0..link_delay} (seeded).
    ``skip_agreeing``: a receiver ignores a message whose winners and bids equal its own, as the
    daemons do (their clocks are then not merged). ``departures``: agents leaving (and rejoining).
    """

    topology: str = "full"
    drop: float = 0.0
    delay: int = 0
    duplicate: float = 0.0
    seed: int = 0
    max_rounds: int | None = None
    link_delay: int = 0
    skip_agreeing: bool = False
    departures: tuple[Departure, ...] = ()

    def __post_init__(self) -> None:
        if self.delay < 0:
            raise ValueError(f"delay: must be >= 0 rounds (got {self.delay})")
        if self.link_delay < 0:
            raise ValueError(f"link_delay: must be >= 0 rounds (got {self.link_delay})")
        if self.max_rounds is not None and self.max_rounds < 1:
            raise ValueError(f"max_rounds: must be >= 1 (got {self.max_rounds})")
        FaultConfig(drop=self.drop, duplicate=self.duplicate)  # validates the probabilities


@dataclass
class SimOutcome:
    """What a simulated run produced: final states, paths and convergence metrics.

    With departures, ``states`` holds a departed agent's last state, its path is empty, and
    ``agree``, ``connected``, ``components`` and ``conflicts`` concern the live agents only.
    """

    states: list[AgentState]
    paths: list[list[int]]
    converged: bool
    agree: bool
    connected: bool
    rounds: int
    messages_sent: int
    messages_dropped: int
    bytes_sent: int
    conflicts: int
    wall_s: float
    time_to_converge_s: float | None
    dmg_violations: int
    warped: int
    heuristic_mismatches: int
    stale_messages: int
    components: list[list[int]] = field(default_factory=list)
    departed: list[int] = field(default_factory=list)
    settled: bool = False  # stopped because every component agreed and was quiet (not at the cap)

    def metrics(self) -> dict:
        """The result document's ``metrics`` section."""
        return {
            "rounds": self.rounds,
            "messages_sent": self.messages_sent,
            "messages_dropped": self.messages_dropped,
            "bytes_sent": self.bytes_sent,
            "wall_s": self.wall_s,
            "time_to_converge_s": self.time_to_converge_s,
            "agree": self.agree,
            "connected": self.connected,
            "dmg": self.dmg_violations == 0,
            "dmg_violations": self.dmg_violations,
            "warped_bids": self.warped,
            "heuristic_mismatches": self.heuristic_mismatches,
            "stale_messages": self.stale_messages,
        }


@dataclass
class Tally:
    """A run's figures, collected in one place as the rounds go."""

    rounds: int = 0
    messages_sent: int = 0
    bytes_sent: int = 0
    quiet: int = 0  # rounds in a row without a change
    converged_at: float | None = None  # seconds from the start, when it converged


def default_round_cap(problem: Problem, diam: int, delay: int) -> int:
    """Rounds allowed before a run is declared not converged (Theorem 1's bound, with slack)."""
    return max(100, 2 * (problem.n_tasks + 5) * (diam + 1) * (delay + 1))


def all_agree(states: Sequence[AgentState], group: Sequence[int] | None = None) -> bool:
    """Whether the agents (of ``group``) hold identical winners and bids."""
    idx = list(range(len(states))) if group is None else list(group)
    if not idx:
        return True
    ref = states[idx[0]]
    return all(np.array_equal(states[g].z, ref.z) and np.array_equal(states[g].y, ref.y) for g in idx[1:])


def live_components(adj: np.ndarray, live: Sequence[bool]) -> list[list[int]]:
    """The connected components of the graph among live agents (departed ones left out)."""
    up = np.asarray(live, dtype=bool)
    return [c for c in components(adj & up[:, None] & up[None, :]) if up[c[0]]]


def _check_graph(graph: np.ndarray, n: int) -> np.ndarray:
    adj = np.asarray(graph, dtype=bool)
    if adj.shape != (n, n) or not np.array_equal(adj, adj.T):
        raise ValueError(f"graph: must be a symmetric ({n}, {n}) boolean matrix")
    adj = adj.copy()
    np.fill_diagonal(adj, False)
    return adj


def _diameter(adj: np.ndarray, comps: list[list[int]]) -> int:
    return max((diameter(adj[np.ix_(c, c)]) or 0 for c in comps), default=0)


class Simulation:
    """CBBA for every agent of ``problem`` in synchronous rounds: :meth:`step` runs one round,
    :meth:`run` rounds until convergence or the round cap, :meth:`outcome` the result so far.

    Each agent is an :class:`~aicbba_daemon.session.session.AgentSession` (the daemon's own), and
    the round's figures are kept in one place, :attr:`tally`. ``graph``: an explicit symmetric
    boolean (N, N) adjacency, used instead of ``config.topology``.
    """

    def __init__(
        self,
        problem: Problem,
        heuristic: str | Sequence[str],
        config: SimConfig = SimConfig(),
        *,
        engines: Sequence[CbbaEngine] | None = None,
        mission: str = "sim",
        graph: np.ndarray | None = None,
    ) -> None:
        self.t0 = time.perf_counter()
        n = problem.n_agents
        heur = [heuristic] * n if isinstance(heuristic, str) else list(heuristic)
        engines = list(engines) if engines is not None else [CbbaEngine(problem, i, heur[i]) for i in range(n)]
        self.config, self.mission, self.n = config, mission, n
        self.adj = adjacency(config.topology, n, problem.start) if graph is None else _check_graph(graph, n)
        self.schedule = Schedule(config.departures, n, config.seed)
        self.live = [True] * n
        self.comps = live_components(self.adj, self.live)
        self.diam = _diameter(self.adj, self.comps)
        delays = config.delay + config.link_delay
        self.cap = config.max_rounds or default_round_cap(problem, self.diam, delays) + self.schedule.last_event
        self.nbrs = [np.flatnonzero(self.adj[i]).tolist() for i in range(n)]
        rules = Rules(skip_repeats=False, skip_agreeing=config.skip_agreeing)
        self.filtered = rules.skip_repeats or rules.skip_agreeing
        self.sessions = [AgentSession(e, rules=rules, neighbors=self.nbrs[i]) for i, e in enumerate(engines)]
        faults = FaultConfig(drop=config.drop, latency=config.delay, duplicate=config.duplicate)
        self.links = [FaultInjector(faults, config.seed, stream=i) for i in range(n)] if faults.active else []
        self.base = (
            np.random.default_rng([config.seed, 0x11AC]).integers(0, config.link_delay + 1, size=(n, n))
            if config.link_delay
            else np.zeros((n, n), dtype=np.int64)
        ).tolist()
        self.clock = [0] * n  # a rejoined agent's clock has moved on past its previous life
        self.sizes: list[int | None] = [None] * n
        self.pending: dict[int, list[list[BidMessage]]] = {}
        self.tally = Tally()
        #: What reached each agent in the last round (before its session's skips).
        self.inboxes: list[list[BidMessage]] = [[] for _ in range(n)]

    @property
    def states(self) -> list[AgentState]:
        """Every agent's current state (a departed agent's last one)."""
        return [s.state for s in self.sessions]

    @property
    def done(self) -> bool:
        """Converged (every component agreed and was quiet after the last event) or at the cap."""
        return self.tally.converged_at is not None or self.tally.rounds >= self.cap

    def step(self) -> bool:
        """One round: the scheduled events, every live agent's step on what reached it, its
        broadcast, the convergence test; whether another round follows."""
        if self.done:
            return False
        tally = self.tally
        rnd, rounds = tally.rounds, tally.rounds + 1
        tally.rounds = rounds
        inboxes = self.inboxes = self.pending.pop(rnd, [[] for _ in range(self.n)])
        any_change = self._events(rounds)
        if any_change:
            self.refresh()
        up = [i for i in range(self.n) if self.live[i]]
        sessions = [self.sessions[i] for i in up]
        boxes = [inboxes[i] for i in up]
        if self.filtered:
            boxes = [[m for m in box if s.accept(m, m, rounds) is None] for s, box in zip(sessions, boxes)]
        for i, (moved, msg) in zip(up, step_sessions(sessions, boxes, [rounds + self.clock[i] for i in up], rounds)):
            any_change |= moved
            self._broadcast(rnd, i, msg)
        tally.quiet = 0 if any_change else tally.quiet + 1
        if rounds > self.schedule.last_event and tally.quiet >= self.diam + 1 and self.agreed():
            tally.converged_at = time.perf_counter() - self.t0
        return not self.done

    def refresh(self) -> None:
        """After :attr:`live` changed from outside the rounds (a live mission's leave): the live
        components and their diameter afresh."""
        self.comps = live_components(self.adj, self.live)
        self.diam = _diameter(self.adj, self.comps)

    def resume(self, rounds: int | None = None) -> None:
        """Go on after a change from outside the rounds (a robot's progress): convergence is
        tested afresh, within ``rounds`` more rounds (default: the first run's cap)."""
        self.tally.converged_at, self.tally.quiet = None, 0
        self.cap = self.tally.rounds + (rounds or self.cap)

    def run(self) -> SimOutcome:
        """Rounds until convergence or the round cap; the outcome."""
        while self.step():
            pass
        return self.outcome()

    def agreed(self) -> bool:
        """Whether every component of live agents holds the same winners and bids."""
        states = self.states
        return all(all_agree(states, c) for c in self.comps)

    def _broadcast(self, rnd: int, i: int, msg: BidMessage) -> None:
        """Agent i's message to each neighbour, through its link's faults and fixed delay."""
        nbrs, size = self.nbrs[i], self.sizes[i]
        if size is None:  # fixed per agent: same fields, same array lengths every round
            size = self.sizes[i] = len(encode_bid(msg, self.mission))
        self.tally.messages_sent += len(nbrs)
        self.tally.bytes_sent += size * len(nbrs)
        delay, pending = self.base[i], self.pending
        for k in nbrs:
            for d in self.links[k].round_deliveries() if self.links else (0,):
                when = rnd + 1 + d + delay[k]
                if when not in pending:
                    pending[when] = [[] for _ in range(self.n)]
                pending[when][k].append(msg)

    def _events(self, rnd: int) -> bool:
        """Apply the departures, releases and rejoins due at round ``rnd``; whether any happened."""
        happened, live, sessions = False, self.live, self.sessions
        for k in self.schedule.leaving(rnd):
            live[k], happened = False, True
        for i, k in self.schedule.released(rnd):
            if live[i]:
                sessions[i].release(k, rnd)
                happened = True
        for k in self.schedule.rejoining(rnd):
            live[k], happened = True, True
            sessions[k].restart(j for j, up in enumerate(live) if not up)  # as a restarted daemon
            self.clock[k] += rnd + self.cap
            for s in sessions:
                s.join((k,))
        return happened

    def outcome(self) -> SimOutcome:
        """The run so far as a :class:`SimOutcome`."""
        states, live, tally = self.states, self.live, self.tally
        up = [s for s, a in zip(states, live) if a]
        agree = all_agree(up)
        paths, conflicts = resolve_conflicts(up)
        it = iter(paths)
        converged_at = tally.converged_at
        return SimOutcome(
            states=states,
            paths=[next(it) if a else [] for a in live],
            converged=converged_at is not None and agree,
            agree=agree,
            connected=len(self.comps) == 1,
            rounds=tally.rounds,
            messages_sent=tally.messages_sent,
            messages_dropped=sum(link.dropped for link in self.links),
            bytes_sent=tally.bytes_sent,
            conflicts=conflicts,
            wall_s=time.perf_counter() - self.t0,
            time_to_converge_s=converged_at if agree else None,
            dmg_violations=sum(s.dmg_violations for s in states),
            warped=sum(s.warped for s in states),
            heuristic_mismatches=sum(s.heuristic_mismatches for s in states),
            stale_messages=sum(s.stale_messages for s in states),
            components=self.comps,
            departed=[i for i, a in enumerate(live) if not a],
            settled=converged_at is not None,
        )


def simulate(
    problem: Problem,
    heuristic: str | Sequence[str],
    config: SimConfig = SimConfig(),
    *,
    engines: Sequence[CbbaEngine] | None = None,
    mission: str = "sim",
    graph: np.ndarray | None = None,
) -> SimOutcome:
    """``Simulation(...).run()``: CBBA for every agent of ``problem`` until convergence or the round cap."""
    return Simulation(problem, heuristic, config, engines=engines, mission=mission, graph=graph).run()


def resolve_conflicts(states: Sequence[AgentState]) -> tuple[list[list[int]], int]:
    """Each agent's path, with any task claimed by several agents kept only by its highest bidder.

    Returns the paths and the number of tasks that were claimed more than once (0 at convergence).
    Dropping a task from a path never breaks its feasibility (triangle inequality).
    """
    owner: dict[int, tuple[float, int]] = {}
    claims: dict[int, int] = {}
    for st in states:
        for j, b in zip(st.bundle, st.bids):
            claims[j] = claims.get(j, 0) + 1
            if j not in owner or (b, -st.index) > (owner[j][0], -owner[j][1]):
                owner[j] = (b, st.index)
    paths = [[j for j in st.path if j not in owner or owner[j][1] == st.index] for st in states]
    return paths, sum(1 for c in claims.values() if c > 1)
