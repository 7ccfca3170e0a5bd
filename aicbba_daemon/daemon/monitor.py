"""The orchestrator's view of a swarm: liveliness tokens, status reports, global convergence.

Global convergence: every live agent (token present, heartbeat fresh) has reported, for the
current mission, ``settled``, the same set of live agents as the monitor sees (so a departure is
only converged once every survivor has released the departed agent), and the same digest as
every live agent it can reach (one digest per connected component of the live communication
graph: a single one unless the topology is, or a departure made it, disconnected).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

from ..core.model import Scenario
from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.wire import Mission, Status, WireError, decode_status
from .membership import Membership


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


def live_components(live: set[int], neighbors: list[list[int]] | None) -> list[list[int]]:
    """The connected components of the live agents' communication graph (all one when full).

    Agents that cannot hear each other, even through others, cannot agree: convergence is judged
    per component (a departure can split a line or a star).
    """
    if neighbors is None:
        return [sorted(live)] if live else []
    todo, out = set(live), []
    while todo:
        stack, comp = [todo.pop()], []
        while stack:
            i = stack.pop()
            comp.append(i)
            nxt = [j for j in neighbors[i] if j in todo]
            todo.difference_update(nxt)
            stack.extend(nxt)
        out.append(sorted(comp))
    return sorted(out)


class SwarmMonitor:
    """Tracks the agents ``agent_ids`` of swarm ``keys`` on ``transport`` (thread-safe)."""

    def __init__(self, transport: Transport, keys: SwarmKeys, agent_ids: tuple[str, ...],
                 *, clock: Callable[[], float] = time.monotonic) -> None:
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
        self.invalid = 0
        transport.watch_tokens(keys.alive(), self._on_token)
        transport.subscribe(keys.status(), self._on_status)

    def _on_token(self, key: str, alive: bool) -> None:
        aid = SwarmKeys.last_chunk(key)
        now = self.clock()
        with self.lock:
            (self.tokens.add if alive else self.tokens.discard)(aid)
            self.token_events.append((now, aid, alive))
            if self.scn is not None and aid in self.scn.agent_index:
                self.members.set_token(self.scn.agent_index[aid], alive, now)

    def _on_status(self, key: str, payload: bytes) -> None:
        with self.lock:
            scn, mission = self.scn, self.mission
            if scn is None or mission is None:
                return
            try:
                st = decode_status(payload, mission=mission.mission_id, n_agents=scn.n_agents, n_tasks=scn.n_tasks)
                if st.agent != SwarmKeys.last_chunk(key) or scn.agent_index.get(st.agent) != st.index:
                    raise WireError("agent: status sender does not match its key")
            except WireError:
                self.invalid += 1
                return
            now = self.clock()
            self.statuses[st.index] = (st, now)
            self.history[st.index] = st
            self.members.beat(st.index, now)

    def alive_ids(self) -> set[str]:
        """The agent ids whose liveliness token is present."""
        with self.lock:
            return set(self.tokens) & set(self.agent_ids)

    def begin(self, scn: Scenario, mission: Mission) -> None:
        """Start watching ``mission`` (statuses of older missions are ignored from now on)."""
        with self.lock:
            self.scn, self.mission = scn, mission
            self.statuses.clear()
            self.history.clear()
            now = self.clock()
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
        """The current live set, how many reported and settled, and whether the swarm converged."""
        with self.lock:
            now = self.clock()
            self.members.sweep(now)
            live = set(self.members.live)
            sts = {i: self.statuses[i] for i in live if i in self.statuses}
            digests = Counter(st.digest for st, _ in sts.values())
            settled = sum(st.settled for st, _ in sts.values())
            groups = live_components(live, self.mission.fault.get("neighbors") if self.mission else None)
            agreed = all(len({sts[i][0].digest for i in g if i in sts}) == 1 for g in groups)
            ok = (bool(live) and len(sts) == len(live) and settled == len(live) and agreed
                  and all(set(st.live) == live for st, _ in sts.values()))
            at = max(t - st.quiet_ms / 1000.0 for st, t in sts.values()) if ok else None
            return Snapshot(live, len(sts), settled, len(digests), ok, at, dict(self.statuses), groups)
