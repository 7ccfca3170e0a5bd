"""The improvement phase in an agent daemon (docs/protocol.md, "The improvement phase").

Once this agent sees its swarm agreed (every live digest its own) on a static mission
(``improve`` set, a full topology, no scheduled network change, not a live mission's child), it
freezes its engine and runs the phase's rounds (``session/phase.py``, with
``algorithms/phase.py``'s ``PhaseAgent``) over ``phase/<id>`` with every live agent; when the
phase ends it sets its CBBA state from the final paths, the same on every agent
(:func:`phase_state`), and keeps the engine frozen on it, so consensus cannot undo the phase.
Statuses say ``settled`` only once the phase ended, so the orchestrator judges the improved
allocation. A change of the agreed state (a departure, a stall, a rejoin) ends the phase, or
unfreezes the engine, and CBBA goes on; a new agreement starts a new phase (at most
:data:`MAX_PHASES` per mission).
"""

from __future__ import annotations

import hashlib
import heapq
import itertools
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ..algorithms.phase import PhaseAgent
from ..core.cbba import NONE, AgentState
from ..core.model import Problem
from ..core.scoring import evaluate, path_length, path_problems, path_score
from ..core.stamps import saturate
from ..session.phase import PhaseRound
from ..transport.faults import FaultInjector
from ..transport.keys import SwarmKeys
from ..transport.phases import decode_phase, encode_phase
from ..transport.wire import Mission, WireError
from .mission import MissionRun

#: Phases one mission runs at most (a new agreement after a departure starts another).
MAX_PHASES = 3
#: How many heartbeat timeouts an ended phase still listens (and re-sends while a neighbour
#: disagrees): a smaller final round heard meanwhile still moves this agent to it.
LINGER = 2.0
#: How much of the settle time the view must have been quiet before a phase starts.
START_QUIET = 0.25
#: The phase's own fault-injection stream (its drops do not shift the bids' stream).
PHASE_STREAM = 1 << 20
#: Phase messages the delivery heap holds at most, per agent of the mission (delays emulated).
HEAP_PER_AGENT = 8
#: A phase's move kinds, as results report them (``algorithms/improve.py``'s ``KINDS``).
KINDS = ("resequence", "release", "relocate", "swap", "cross", "replace", "tails", "insert", "gather")


def static_reason(mission: Mission) -> str | None:
    """Why ``mission`` runs no phase even with ``improve`` set (None: it runs one)."""
    n = len(mission.scenario.get("agents", ()))
    nbrs = mission.fault.get("neighbors")
    if mission.parent or mission.joined:
        return "a live mission (its tasks or agents changed) keeps CBBA's allocation"
    if mission.fault.get("schedule"):
        return "scheduled network changes (partitions, heals) keep CBBA's allocation"
    if nbrs is not None and any(len(row) != n - 1 for row in nbrs):
        return "the phase needs every agent to hear every other (a full topology)"
    return None


def phase_state(problem: Problem, state: AgentState, paths: list[list[int]], stamp: int) -> AgentState:
    """The CBBA state of agent ``state.index`` holding ``paths`` (every agent's): each task won by
    the agent whose path holds it, at a bid of what removing it would cost that path (never below
    a millionth), its own bundle the path; the same (y, z) on every agent for the same paths."""
    m = problem.n_tasks
    y, z = np.zeros(m), np.full(m, NONE, dtype=np.int32)
    for a, path in enumerate(paths):
        whole = path_score(problem, a, path)
        for pos, j in enumerate(path):
            y[j] = max(whole - path_score(problem, a, path[:pos] + path[pos + 1 :]), 1e-6)
            z[j] = a
    own = tuple(int(j) for j in paths[state.index])
    s = state.s.copy()
    s[state.index] = saturate(max(int(s[state.index]) + 1, stamp))
    return replace(state, y=y, z=z, s=s, bundle=own, path=own, bids=tuple(float(y[j]) for j in own), needs_build=False)


class PhaseBox:
    """The transport side: the newest phase message of each agent of the mission (thread-safe)."""

    def __init__(self, wake: Callable[[], None]) -> None:
        self.lock, self.wake = threading.Lock(), wake
        self.agents: frozenset[str] = frozenset()
        self.box: dict[str, bytes] = {}

    def set_mission(self, agents: frozenset[str]) -> None:
        with self.lock:
            self.agents, self.box = agents, {}

    def on_phase(self, key: str, payload: bytes) -> None:
        aid = SwarmKeys.last_chunk(key)
        with self.lock:
            if aid not in self.agents:
                return
            self.box[aid] = payload
        self.wake()

    def take(self) -> list[tuple[str, bytes]]:
        with self.lock:
            out, self.box = list(self.box.items()), {}
        return out


class PhaseDriver:
    """Agent ``run.index``'s improvement phases in mission ``run``; ``put`` sends a phase message."""

    def __init__(self, run: MissionRun, put: Callable[[bytes], None]) -> None:
        self.run, self.put = run, put
        self.enabled = run.mission.improve and static_reason(run.mission) is None
        self.phase: PhaseRound | None = None
        self.origin: AgentState | None = None  # the agreed state the phase started from
        self.paths_ok: dict[int, list[int]] = {}  # each sender's agreed path, once checked against it
        self.frozen: str | None = None  # the digest of the adopted phase result
        self.frozen_live: tuple[int, ...] = ()  # and the live agents it was adopted among
        self.adopted: int | None = None  # the final round adopted
        self.started, self.done_at, self.t_start = 0, math.inf, 0.0
        self.cpu_start = 0.0  # the process's CPU time (all its threads) when the phase started
        self.apart_since = math.inf  # since when a live neighbour says another digest than the adopted one
        self.early: dict[int, dict[str, Any]] = {}
        self.heap: list[tuple[float, int, dict[str, Any]]] = []
        self.seq = itertools.count()
        seed = int(run.mission.fault.get("seed", run.mission.seed))
        self.injector = FaultInjector(run.injector.config, seed, stream=run.index + PHASE_STREAM)
        self.figures: Counter[str] = Counter()  # what the status counters carry (``phase_*``)
        self.origin_digest = ""
        self.before, self.shorter = 0.0, 0  # the start paths' score, and how many got shorter

    def holds(self) -> bool:
        """Whether the engine must not step: a phase runs, or its result is the state."""
        return self.phase is not None or (self.frozen is not None and self.frozen == self.run.session.own_digest())

    def pending(self) -> bool:
        """Whether the state still awaits its phase: one runs, or will once this agent sees the
        swarm agreed (statuses then say not settled, so the orchestrator never sees an agreement
        on the state before the phase, even while this agent's view of a neighbour lags)."""
        if self.phase is not None:
            return not self.phase.done
        return self._improvable()

    def _improvable(self) -> bool:
        """Whether a phase may start on the current state once it is agreed."""
        s = self.run.session
        if not self.enabled or self.started >= MAX_PHASES or s.locked or s.done or s.excluded or s.reported:
            return False
        held = s.state.z[s.state.z >= 0]
        return s.own_digest() != self.frozen and bool(np.isin(held, s.live()).all())

    def hear(self, aid: str, payload: bytes, now: float) -> None:
        """A phase message on ``aid``'s key: decoded (a bad one raises :class:`WireError`), its
        agreed path checked against the winners, then through the fault injector."""
        run = self.run
        k = run.scn.agent_index.get(aid)
        if not self.enabled or k is None or k == run.index or not run.session.hears(k):
            return
        msg = decode_phase(payload, mission=run.mission.mission_id, n_agents=run.scn.n_agents, n_tasks=run.scn.n_tasks)
        if msg["agent"] != k:
            raise WireError(f"agent: index {msg['agent']} does not match key '{aid}'")
        self.figures["phase_received"] += 1
        for delay in self.injector.deliveries():
            if len(self.heap) >= HEAP_PER_AGENT * run.scn.n_agents:  # delayed messages of a flood
                self.figures["overflow"] += 1
                continue
            heapq.heappush(self.heap, (now + delay / 1000.0, next(self.seq), msg))

    def _deliver(self, now: float) -> None:
        while self.heap and self.heap[0][0] <= now:
            msg = heapq.heappop(self.heap)[2]
            if self.phase is not None and msg["key"] == self.phase.key:
                if self._path_ok(msg):
                    self.phase.receive(msg, now)
            else:
                self.early[msg["agent"]] = msg

    def _path_ok(self, msg: dict[str, Any]) -> bool:
        """Whether the sender's agreed path holds exactly the tasks the agreed winners give it, in
        a feasible order (checked once per sender and path: every resend carries it again)."""
        assert self.origin is not None
        k, path = msg["agent"], msg["path"]
        if self.paths_ok.get(k) == path:
            return True
        held = {int(j) for j in np.flatnonzero(self.origin.z == k)}
        ok = len(path) == len(held) and set(path) == held and not path_problems(self.run.scn.problem, k, path)
        if ok:
            self.paths_ok[k] = list(path)
        else:
            self.figures["phase_refused"] += 1
        return ok

    def _start_at(self) -> float:
        """When to start (inf: not while the view stays as it is): every live neighbour's last
        digest is this agent's own, and then once the view has been quiet for :data:`START_QUIET`
        of the settle time (equal digests everywhere are CBBA's fixed point; one that was not, a
        neighbour that moves on, ends round 0 at once)."""
        s = self.run.session
        if not (s.state.steps and not s.disagrees() and self._improvable()):
            return math.inf
        return s.quiet_since() + START_QUIET * s.timing.settle_s

    def _start(self, now: float) -> None:
        s, run = self.run.session, self.run
        problem, i = run.scn.problem, run.index
        self.origin, live, dig = s.state, s.live(), s.own_digest()
        self.paths_ok = {}
        self.origin_digest = dig
        self.started += 1
        self.t_start, self.done_at, self.adopted = now, math.inf, None
        self.cpu_start = time.process_time()
        key = hashlib.blake2b(f"{dig}:{live}".encode(), digest_size=8).hexdigest()

        def make(paths: list[list[int]]) -> PhaseAgent:
            agent = PhaseAgent(problem, i, paths)
            lengths = [
                (path_length(problem, a, p), path_length(problem, a, q))
                for a, (p, q) in enumerate(zip(paths, agent.paths))
            ]
            self.before, self.shorter = evaluate(problem, paths).score, sum(q < p - 1e-9 for p, q in lengths)
            return agent

        t = s.timing
        self.phase = PhaseRound(
            i,
            run.scn.n_agents,
            key,
            live,
            s.state.path,
            make,
            now,
            resend_s=t.period_s,
            round_timeout_s=t.dead_s,
        )
        for msg in [m for m in self.early.values() if m["key"] == key]:
            if self._path_ok(msg):
                self.phase.receive(msg, now)
        self.early.clear()

    def work(self, now: float, stamp: int) -> None:
        """The phase's due work at ``now`` (``stamp``: the engine clock a result is adopted at)."""
        if not self.enabled:
            return
        self._deliver(now)
        s, phase = self.run.session, self.phase
        dig, live = s.own_digest(), s.live()
        moved = phase is not None and phase.round == 0 and s.disagrees()  # a neighbour went on in CBBA
        if phase is not None and not phase.done and (live != phase.live or dig != self.origin_digest or moved):
            self._end("phase_aborted")  # the agreed state moved on (a departure, a stall): CBBA goes on
        elif self.frozen is not None and (dig != self.frozen or live != self.frozen_live):
            self._end("phase_released")  # a departure, a rejoin or a stall after it: CBBA goes on
        self._apart(now)
        if self.phase is None and now >= self._start_at():
            self._start(now)
        phase = self.phase
        if phase is None:
            return
        phase.work(now)
        if phase.done and phase.final != self.adopted:
            self._adopt(phase, now, stamp)
        if phase.due(now, waiting=s.disagrees()):
            self.put(encode_phase(self.run.mission.mission_id, phase.message(now)))
            self.figures["phase_sent"] += 1
        if phase.done and now - self.done_at > LINGER * s.timing.dead_s:
            self.phase = None  # nobody lacks it any more, or nobody will hear it

    def _apart(self, now: float) -> None:
        """A result adopted while a live neighbour says another digest for longer than ``dead_ms``
        (the agents ended apart, or it went on): unfreeze, and CBBA resolves it."""
        s = self.run.session
        if self.frozen is None or (self.phase is not None and not self.phase.done) or not s.disagrees():
            self.apart_since = math.inf
        elif self.apart_since == math.inf:
            self.apart_since = now
        elif now - self.apart_since > s.timing.dead_s:
            self._end("phase_apart")
            self.apart_since = math.inf

    def _adopt(self, phase: PhaseRound, now: float, stamp: int) -> None:
        """Set the CBBA state from the phase's final paths (or back to the agreed state: also when
        they are the agreed paths, so a phase that found nothing changes nothing)."""
        s, problem = self.run.session, self.run.scn.problem
        assert self.origin is not None
        paths = None if phase.paths == phase.start_paths else phase.paths
        new = self.origin if paths is None else phase_state(problem, s.state, paths, stamp)
        s.adopt(new, now)
        self.frozen, self.adopted, self.done_at = s.own_digest(), phase.final, now
        self.frozen_live = phase.live
        f = self.figures
        after = evaluate(problem, paths).score if paths is not None else self.before
        f["phase_gain_micro"] = max(0, round((after - self.before) * 1e6))
        f["phase_rounds"] = int(phase.final or 0)
        f["phase_ms"] = int((now - self.t_start) * 1000)
        f["phase_cpu_ms"] += int((time.process_time() - self.cpu_start) * 1000)  # reported only: no rule reads it
        f["phase_timeouts"] += int(phase.timed_out)
        f["phases"] = self.started
        moves = phase.final_moves
        for kind in KINDS:
            f[f"phase_moves_{kind}"] = moves.get(kind, 0)
        f["phase_moves_resequence"] = self.shorter if paths is not None else 0

    def _end(self, why: str) -> None:
        """Stop the phase, if one runs, and let the engine step again."""
        self.figures[why] += 1
        self.phase, self.frozen = None, None

    def next_deadline(self) -> float:
        """When the phase next has something to do (inf: nothing): also when a phase is to start
        (the view quiet for :data:`START_QUIET` of the settle time), so an agreed agent does not
        wait for whatever wakes it next (its settlement, a whole settle time later, or a beat)."""
        s = self.run.session
        nxt = self.heap[0][0] if self.heap else math.inf
        if self.phase is not None:
            nxt = min(nxt, self.phase.next_deadline(), self.done_at + LINGER * s.timing.dead_s)
        elif self.enabled:
            nxt = min(nxt, self._start_at())  # the deadline and the start read the same rule
        return min(nxt, self.apart_since + s.timing.dead_s)
