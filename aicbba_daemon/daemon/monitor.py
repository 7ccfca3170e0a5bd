"""The orchestrator's view of a swarm: liveliness tokens, verified status reports, agreement.

Nothing an agent says is taken on its word. A status is accepted only when it decodes, its key
names its sender, its (y, z) hash to its digest, its path holds exactly the tasks its z gives
it, and that path is feasible; anything else is counted per agent and kind
(:attr:`SwarmMonitor.suspicious`). An agent is **live** while its liveliness token is present
and its beats (or statuses) keep arriving within its timeout (``session/membership.py``);
**silent** when its token is present but its heartbeats stopped; **departed** when its token
vanished. Statuses are sent on change: a beat naming a status revision the monitor lacks makes
it ask for that status (:meth:`SwarmMonitor.ask`), and :meth:`SwarmMonitor.refresh` asks every
agent before a result.

Agreement is judged per component of the live agents' hearing graph: an edge joins two live
agents that each list the other among the agents they hear (``live`` in their statuses) and
that the topology lets talk. A component has agreed when every member reported, for the current
mission, ``settled`` and the same digest, and hears at least its component and nobody the
monitor considers gone (so a departure is agreed only once every survivor released it). The
swarm has converged when one component holds every live agent and it has agreed.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from ..core.model import Scenario
from ..core.scoring import path_problems
from ..session.membership import Membership
from ..transport.beats import MAX_BEAT_BYTES, decode_beat, encode_ask
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.wire import MAX_MESSAGE_BYTES, Mission, MissionMismatch, Status, WireError, decode_status
from .buckets import TokenBuckets

#: Statuses accepted per agent key and second (bursts up to :data:`STATUS_BURST`); the rest are
#: counted as ``rate_limited_status`` and not decoded. Agents send one per period plus changes.
STATUS_RATE = 200.0
STATUS_BURST = 100.0
#: Beats accepted per agent key and second (an agent beats four times per heartbeat timeout).
BEAT_RATE = 50.0
BEAT_BURST = 20.0
#: Seconds before the status of one agent is asked for again (the first answer may be on its way).
ASK_AGAIN_S = 0.5
#: Seconds after our publication before agents that never reported our mission, all reporting
#: another one, mean ours was superseded (a slow agent may still be reading ours).
SUPERSEDED_S = 5.0


@dataclass
class Snapshot:
    """What the monitor knows at one instant (times in seconds on the monitor's clock)."""

    live: set[int]
    reported: int
    settled: int
    digests: int
    converged: bool
    converged_at: float | None = None
    statuses: dict[int, tuple[Status, float]] = field(default_factory=dict)
    groups: list[list[int]] = field(default_factory=list)
    agreed: bool = False
    silent: set[int] = field(default_factory=set)
    departed: set[int] = field(default_factory=set)
    state_key: tuple | None = None
    superseded_by: str | None = None  # the mission the agents run instead of ours (see SwarmMonitor)


def live_components(
    live: set[int], neighbors: list[list[int]] | None, hears: dict[int, set[int]] | None = None
) -> list[list[int]]:
    """The connected components of the live agents' communication graph (all one when full).

    Two live agents are joined when the topology (``neighbors``, None = everyone) lets them talk
    and, when ``hears`` is given, each hears the other. Agents that cannot hear each other, even
    through others, cannot agree: agreement is judged per component.
    """

    def linked(i: int, j: int) -> bool:
        if neighbors is not None and j not in neighbors[i]:
            return False
        return hears is None or (j in hears.get(i, ()) and i in hears.get(j, ()))

    todo, out = set(live), []
    while todo:
        stack, comp = [todo.pop()], []
        while stack:
            i = stack.pop()
            comp.append(i)
            nxt = [j for j in todo if linked(i, j)]
            todo.difference_update(nxt)
            stack.extend(nxt)
        out.append(sorted(comp))
    return sorted(out)


class SwarmMonitor:
    """Tracks the agents ``agent_ids`` of swarm ``keys`` on ``transport`` (thread-safe)."""

    def __init__(
        self,
        transport: Transport,
        keys: SwarmKeys,
        agent_ids: tuple[str, ...],
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.transport, self.keys, self.clock = transport, keys, clock
        self.agent_ids = tuple(agent_ids)
        self.lock = threading.Lock()
        self.tokens: set[str] = set()
        self.token_events: list[tuple[float, str, bool]] = []
        self.scn: Scenario | None = None
        self.mission: Mission | None = None
        self.members = Membership(0, 1e12, since=clock())
        self.statuses: dict[int, tuple[Status, float]] = {}
        self.history: dict[int, Status] = {}
        self.suspicious: Counter[str] = Counter()
        self.past_missions: set[str] = set()
        self.others: dict[int, tuple[str, float]] = {}  # agent -> (another mission it reported, when)
        self.moved_on: Counter[str] = Counter()  # statuses of agents that left our mission for another
        self.t_begin = clock()
        self.buckets = TokenBuckets(STATUS_RATE, STATUS_BURST)
        self.beat_buckets = TokenBuckets(BEAT_RATE, BEAT_BURST)
        self.to_ask: set[int] = set()  # agents whose beats name a status we have not received
        self.asked: dict[int, float] = {}
        self.asks_sent = 0
        transport.watch_tokens(keys.alive(), self._on_token)
        transport.subscribe(keys.status(), self._on_status, max_bytes=MAX_MESSAGE_BYTES)
        transport.subscribe(keys.beat(), self._on_beat, max_bytes=MAX_BEAT_BYTES)

    @property
    def invalid(self) -> int:
        """Statuses refused for any reason (every kind counted in :attr:`suspicious`)."""
        return sum(self.suspicious.values())

    def suspicious_of(self, kind: str) -> int:
        """How many statuses were refused as ``kind`` (any agent key)."""
        return sum(n for k, n in self.suspicious.items() if k.startswith(kind + ":"))

    def _on_token(self, key: str, alive: bool) -> None:
        aid = SwarmKeys.last_chunk(key)
        now = self.clock()
        with self.lock:
            (self.tokens.add if alive else self.tokens.discard)(aid)
            self.token_events.append((now, aid, alive))
            if self.scn is not None and aid in self.scn.agent_index:
                i = self.scn.agent_index[aid]
                self.members.set_token(i, alive, now)
                if not alive:  # departed: its last status is obsolete, a restarted process reports anew
                    self.statuses.pop(i, None)

    def _count(self, kind: str, key: str) -> None:
        self.suspicious[f"{kind}:{SwarmKeys.last_chunk(key)[:64]}"] += 1

    def _on_status(self, key: str, payload: bytes) -> None:
        now = self.clock()
        with self.lock:
            scn, mission = self.scn, self.mission
            if scn is None or mission is None:
                return
            if SwarmKeys.last_chunk(key) not in scn.agent_index:  # one counter for every stranger's key
                self.suspicious["foreign_sender:?"] += 1
                return
            if not self.buckets.take(key, now):
                self._count("rate_limited_status", key)
                return
            try:
                st = decode_status(payload, mission=mission.mission_id, n_agents=scn.n_agents, n_tasks=scn.n_tasks)
            except MissionMismatch as exc:  # the key is a scenario agent's (checked above)
                self._other_mission(scn, key, exc.got, now)
                return
            except WireError as exc:
                self._refused(key, str(exc))
                return
            if st.agent != SwarmKeys.last_chunk(key) or scn.agent_index.get(st.agent) != st.index:
                self._count("forged_sender", key)
                return
            if path_problems(scn.problem, st.index, st.path):
                self._count("rejected_path", key)
                return
            prev = self.statuses.get(st.index)
            if prev is not None and st.rounds < prev[0].rounds:
                self._count("status_regression", key)  # rounds went back: two senders claim this agent
            self.statuses[st.index] = (st, now)
            self.history[st.index] = st
            self.members.beat(st.index, now)
            self.to_ask.discard(st.index)

    def _other_mission(self, scn: Scenario, key: str, got: str, now: float) -> None:
        """A well-formed status or beat of another mission on a scenario agent's key (lock held)."""
        i = scn.agent_index[SwarmKeys.last_chunk(key)]
        if got not in self.past_missions and i in self.history:
            self.others[i] = (got, now)  # it moved on to another mission: not suspicious
            self.moved_on[got] += 1
            return
        if got not in self.past_missions:
            self.others[i] = (got, now)  # still its previous mission, or one that superseded ours
        self._count("stale_mission", key)

    def _on_beat(self, key: str, payload: bytes) -> None:
        """A beat: the agent's heartbeat; a revision newer than its last status we hold means a
        status was lost (or is on its way): it is asked for (see :meth:`ask`)."""
        now = self.clock()
        with self.lock:
            scn, mission = self.scn, self.mission
            aid = SwarmKeys.last_chunk(key)
            if scn is None or mission is None or aid not in scn.agent_index:
                return
            if not self.beat_buckets.take(key, now):
                self._count("rate_limited_beat", key)
                return
            try:
                beat = decode_beat(payload, mission=mission.mission_id, n_agents=scn.n_agents)
            except MissionMismatch as exc:
                self._other_mission(scn, key, exc.got, now)
                return
            except WireError:
                self._count("invalid_beat", key)
                return
            if beat.sender != scn.agent_index[aid]:
                self._count("forged_sender", key)
                return
            self.members.beat(beat.sender, now, full=False)
            held = self.statuses.get(beat.sender)
            if beat.rev > (held[0].rev if held is not None else 0):
                self.to_ask.add(beat.sender)

    def ask(self) -> None:
        """Ask for the statuses that beats say we missed (each agent at most every :data:`ASK_AGAIN_S`)."""
        now = self.clock()
        with self.lock:
            if self.mission is None or not self.to_ask:
                return
            due = sorted(i for i in self.to_ask if now - self.asked.get(i, -1e9) >= ASK_AGAIN_S)
            self.to_ask.difference_update(due)
            mission_id = self.mission.mission_id
            for i in due:
                self.asked[i] = now
        if due:
            self.transport.put(self.keys.ask, encode_ask(mission_id, tuple(due)))
            self.asks_sent += 1

    def refresh(self, timeout_s: float) -> bool:
        """Ask every live agent for its status and wait (at most ``timeout_s`` of real time) until
        each answered: statuses are sent on change, so the counters a result reports are made
        current here. Whether every live agent answered."""
        with self.lock:
            if self.mission is None:
                return True
            held = {i: self.statuses[i][0].rev if i in self.statuses else 0 for i in self.members.live}
            mission_id = self.mission.mission_id
        deadline, next_ask = time.monotonic() + timeout_s, 0.0
        while True:
            if time.monotonic() >= next_ask:
                self.transport.put(self.keys.ask, encode_ask(mission_id))
                self.asks_sent += 1
                next_ask = time.monotonic() + ASK_AGAIN_S
            with self.lock:
                waiting = [
                    i
                    for i, rev in held.items()
                    if self.members.token[i] and (i not in self.statuses or self.statuses[i][0].rev <= rev)
                ]
            if not waiting:
                return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)

    def _refused(self, key: str, reason: str) -> None:
        if reason.startswith(("path:", "digest:", "z:", "y:")):
            self._count("rejected_path", key)  # a path or state that contradicts its own winners
        else:
            self._count("invalid_status", key)

    def alive_ids(self) -> set[str]:
        """The agent ids whose liveliness token is present."""
        with self.lock:
            return set(self.tokens) & set(self.agent_ids)

    def begin(self, scn: Scenario, mission: Mission) -> None:
        """Start watching ``mission`` (statuses of older missions are ignored from now on)."""
        with self.lock:
            if self.mission is not None:
                self.past_missions.add(self.mission.mission_id)
            self.scn, self.mission = scn, mission
            self.statuses.clear()
            self.history.clear()
            self.suspicious.clear()
            self.others.clear()
            self.moved_on.clear()
            self.to_ask.clear()
            self.asked.clear()
            now = self.t_begin = self.clock()
            self.members = Membership(scn.n_agents, mission.dead_ms / 1000.0, since=now)
            for aid in self.tokens:
                if aid in scn.agent_index:
                    self.members.set_token(scn.agent_index[aid], True, now)

    def reported_since(self, aid: str, t: float) -> bool:
        """Whether agent ``aid`` sent a status of the current mission after time ``t``."""
        with self.lock:
            i = self.scn.agent_index.get(aid) if self.scn is not None else None
            return i is not None and i in self.statuses and self.statuses[i][1] > t

    def forget(self, aid: str) -> None:
        """Drop the last status of agent ``aid`` (killed: a restarted one must report anew)."""
        with self.lock:
            if self.scn is not None and aid in self.scn.agent_index:
                self.statuses.pop(self.scn.agent_index[aid], None)

    def snapshot(self) -> Snapshot:
        """The live, silent and departed agents, the components and whether they agreed (first
        asking for the statuses that beats say were missed)."""
        self.ask()
        with self.lock:
            now = self.clock()
            self.members.sweep(now)
            live = set(self.members.live)
            n = self.scn.n_agents if self.scn is not None else 0
            silent = {i for i in range(n) if self.members.token[i] and i not in live}
            departed = {i for i in range(n) if not self.members.token[i]}
            sts = {i: self.statuses[i] for i in live if i in self.statuses}
            hears = {i: set(st.live) for i, (st, _) in sts.items()}
            nbrs = self.mission.fault.get("neighbors") if self.mission else None
            groups = live_components(live, nbrs, hears)
            agreed = bool(live) and all(self._agreed(g, sts, live) for g in groups)
            converged = agreed and len(groups) == 1
            at = max(t - st.quiet_ms / 1000.0 for st, t in sts.values()) if agreed else None
            key = tuple((tuple(g), sts[g[0]][0].digest) for g in groups) if agreed else None
            return Snapshot(
                live,
                len(sts),
                sum(st.settled for st, _ in sts.values()),
                len({st.digest for st, _ in sts.values()}),
                converged,
                at,
                dict(self.statuses),
                groups,
                agreed,
                silent,
                departed,
                key,
                self._superseded(now, n),
            )

    def _superseded(self, now: float, n: int) -> str | None:
        """The mission every agent holding a token runs instead of ours, once that is clear: each
        reported it within ``dead_ms`` and after its last status of ours, ``dead_ms`` after it left
        ours (its mission came after ours), or :data:`SUPERSEDED_S` after ours was published when
        it never reported ours (a mission published just after ours, or ours never reached it)."""
        if self.mission is None:
            return None
        dead_s = self.mission.dead_ms / 1000.0
        holders = [i for i in range(n) if self.members.token[i]]
        ids = set()
        for i in holders:
            other = self.others.get(i)
            if other is None or now - other[1] > dead_s:
                return None
            ours = self.statuses.get(i)
            if ours is not None and ours[1] >= other[1]:
                return None
            if i not in self.history and now - self.t_begin < max(SUPERSEDED_S, 3 * dead_s):
                return None
            ids.add(other[0])
        return ids.pop() if len(ids) == 1 and now - self.t_begin >= dead_s else None

    @staticmethod
    def _agreed(group: list[int], sts: dict[int, tuple[Status, float]], live: set[int]) -> bool:
        if not all(i in sts and sts[i][0].settled for i in group):
            return False
        if len({sts[i][0].digest for i in group}) != 1:
            return False
        return all(set(group) <= set(sts[i][0].live) <= live for i in group)
