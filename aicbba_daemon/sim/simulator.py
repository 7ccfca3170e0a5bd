"""The in-process network simulator: N engine agents in synchronous rounds over a communication graph.

Each round every agent steps on the messages that reached it, then broadcasts its state to its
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

from ..core.cbba import AgentState, BidMessage, CbbaEngine, changed, step_all
from ..core.model import Problem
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


def simulate(
    problem: Problem,
    heuristic: str | Sequence[str],
    config: SimConfig = SimConfig(),
    *,
    engines: Sequence[CbbaEngine] | None = None,
    mission: str = "sim",
    graph: np.ndarray | None = None,
) -> SimOutcome:
    """Run CBBA for every agent of ``problem`` until convergence or the round cap.

    ``graph``: an explicit symmetric boolean (N, N) adjacency, used instead of ``config.topology``.
    """
    t0 = time.perf_counter()
    n = problem.n_agents
    heur = [heuristic] * n if isinstance(heuristic, str) else list(heuristic)
    engines = list(engines) if engines is not None else [CbbaEngine(problem, i, heur[i]) for i in range(n)]
    adj = adjacency(config.topology, n, problem.start) if graph is None else _check_graph(graph, n)
    sched = Schedule(config.departures, n, config.seed)
    live = [True] * n
    comps = live_components(adj, live)
    diam = _diameter(adj, comps)
    cap = config.max_rounds or default_round_cap(problem, diam, config.delay + config.link_delay) + sched.last_event
    nbrs = [np.flatnonzero(adj[i]).tolist() for i in range(n)]
    faults = FaultConfig(drop=config.drop, latency=config.delay, duplicate=config.duplicate)
    faulty = faults.active
    links = [FaultInjector(faults, config.seed, stream=i) for i in range(n)] if faulty else []
    base = (
        np.random.default_rng([config.seed, 0x11AC]).integers(0, config.link_delay + 1, size=(n, n))
        if config.link_delay
        else np.zeros((n, n), dtype=np.int64)
    ).tolist()

    states = [e.initial_state() for e in engines]
    gone: list[set[int]] = [set() for _ in range(n)]  # whom each agent has released
    clock = [0] * n  # a rejoined agent's clock has moved on past its previous life
    sizes: list[int | None] = [None] * n
    pending: dict[int, list[list[BidMessage]]] = {}
    sent = nbytes = 0
    quiet = 0
    rounds = 0
    converged_at: float | None = None
    for rnd in range(cap):
        rounds = rnd + 1
        inboxes = pending.pop(rnd, [[] for _ in range(n)])
        any_change = _events(sched, rounds, engines, states, live, gone, clock, cap)
        if any_change:
            comps = live_components(adj, live)
            diam = _diameter(adj, comps)
        up = [i for i in range(n) if live[i]]
        boxes = [inboxes[i] for i in up]
        if config.skip_agreeing:
            boxes = [[m for m in box if not _agrees(m, states[i])] for i, box in zip(up, boxes)]
        stepped = step_all(
            [engines[i] for i in up],
            [states[i] for i in up],
            boxes,
            [rounds + clock[i] for i in up],
            [frozenset(gone[i]) for i in up],
        )
        for i, (new, msg) in zip(up, stepped):
            any_change |= changed(states[i], new)
            states[i] = new
            size = sizes[i]
            if size is None:  # fixed per agent: same fields, same array lengths every round
                size = sizes[i] = len(encode_bid(msg, mission))
            sent += len(nbrs[i])
            nbytes += size * len(nbrs[i])
            delay = base[i]
            for k in nbrs[i]:
                for d in links[k].round_deliveries() if faulty else (0,):
                    when = rnd + 1 + d + delay[k]
                    if when not in pending:
                        pending[when] = [[] for _ in range(n)]
                    pending[when][k].append(msg)
        quiet = 0 if any_change else quiet + 1
        if rounds > sched.last_event and quiet >= diam + 1 and all(all_agree(states, c) for c in comps):
            converged_at = time.perf_counter() - t0
            break
    return _outcome(states, comps, live, rounds, converged_at, sent, links, nbytes, t0)


def _events(
    sched: Schedule,
    rnd: int,
    engines: list[CbbaEngine],
    states: list[AgentState],
    live: list[bool],
    gone: list[set[int]],
    clock: list[int],
    jump: int,
) -> bool:
    """Apply the departures, releases and rejoins due at round ``rnd``; whether any happened."""
    happened = False
    for k in sched.leaving(rnd):
        live[k], happened = False, True
    for i, k in sched.released(rnd):
        if live[i]:
            states[i] = engines[i].release_agent(states[i], k)
            gone[i].add(k)
            happened = True
    for k in sched.rejoining(rnd):
        live[k], happened = True, True
        states[k], clock[k] = engines[k].initial_state(), clock[k] + rnd + jump
        gone[k] = {j for j, up in enumerate(live) if not up}  # as a restarted daemon: no token, not live
        for i in range(len(gone)):
            gone[i].discard(k)
    return happened


def _agrees(msg: BidMessage, state: AgentState) -> bool:
    return np.array_equal(msg.z, state.z) and np.array_equal(msg.y, state.y)


def _outcome(states, comps, live, rounds, converged_at, sent, links, nbytes, t0) -> SimOutcome:
    up = [s for s, a in zip(states, live) if a]
    agree = all_agree(up)
    paths, conflicts = resolve_conflicts(up)
    it = iter(paths)
    paths = [next(it) if a else [] for a in live]
    return SimOutcome(
        states=states,
        paths=paths,
        converged=converged_at is not None and agree,
        agree=agree,
        connected=len(comps) == 1,
        rounds=rounds,
        messages_sent=sent,
        messages_dropped=sum(link.dropped for link in links),
        bytes_sent=nbytes,
        conflicts=conflicts,
        wall_s=time.perf_counter() - t0,
        time_to_converge_s=converged_at if agree else None,
        dmg_violations=sum(s.dmg_violations for s in states),
        warped=sum(s.warped for s in states),
        heuristic_mismatches=sum(s.heuristic_mismatches for s in states),
        stale_messages=sum(s.stale_messages for s in states),
        components=comps,
        departed=[i for i, a in enumerate(live) if not a],
        settled=converged_at is not None,
    )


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
