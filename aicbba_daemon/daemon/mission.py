"""One agent's part in one mission: engine state, fault injector, neighbours, liveness, timers."""

from __future__ import annotations

import itertools
from typing import Any

from ..core.cbba import BidMessage, CbbaEngine
from ..core.model import Scenario
from ..transport.faults import FaultConfig, FaultInjector
from ..transport.wire import Mission
from .membership import Membership


def _neighbors(fault: dict[str, Any], index: int, n: int) -> set[int]:
    """This agent's neighbours from the mission's ``neighbors`` lists (all others when absent)."""
    lists = fault.get("neighbors")
    if lists is None:
        return set(range(n)) - {index}
    if not isinstance(lists, list) or len(lists) != n or not all(isinstance(x, list) for x in lists):
        raise ValueError("fault.neighbors: must hold one list per agent")
    mine = lists[index]
    if not all(isinstance(j, int) and 0 <= j < n and j != index for j in mine):
        raise ValueError("fault.neighbors: entries must be other agents' indices")
    return set(mine)


class MissionRun:
    """One agent's part in one mission: engine state, fault injector, neighbours, liveness."""

    def __init__(self, mission: Mission, scn: Scenario, index: int, heuristic: str,
                 fault: dict[str, Any], tokens: set[str], now: float) -> None:
        n = scn.n_agents
        self.mission, self.scn, self.index, self.heuristic = mission, scn, index, heuristic
        self.engine = CbbaEngine(scn.problem, index, heuristic)
        self.state = self.engine.initial_state()
        self.neighbors = _neighbors(fault, index, n)
        faults = FaultConfig(drop=fault.get("drop", 0.0), latency=fault.get("latency_ms", 0.0),
                             jitter=fault.get("jitter_ms", 0.0), duplicate=fault.get("duplicate", 0.0))
        self.injector = FaultInjector(faults, int(fault.get("seed", mission.seed)), stream=index)
        self.members = Membership(n, mission.dead_ms / 1000.0, since=now)
        for aid in tokens:
            if aid in scn.agent_index:
                self.members.set_token(scn.agent_index[aid], True, now)
        self.members.set_token(index, True, now)
        self.heap: list[tuple[float, int, BidMessage, bytes]] = []
        self.seq = itertools.count()
        self.last_delivered: dict[int, bytes] = {}
        self.nb_digest: dict[int, tuple[str, float]] = {}
        self.last_change = self.last_tick = now
        self.dirty = True
        self.next_bid = self.next_status = now
        self.last_report: tuple | None = None
        self.settled = False


