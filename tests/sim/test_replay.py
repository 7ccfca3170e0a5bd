"""One recorded message sequence, two drivers, the same decisions.

The simulator runs a ring of agents in rounds (one departs; the survivors release it); the
messages that reached agent 0 in each round are recorded. The same sequence is then replayed
to a real :class:`~aicbba_daemon.daemon.agent.AgentDaemon` for agent 0 on the in-memory bus,
with a fake clock (one period per round) and a fake wall clock whose milliseconds are the round
number, the departed agent's liveliness token withdrawn at its release round. After every round
the daemon's winners, bids, bundle and path equal the simulated agent's, and so do the clock
stamps it learned of the others: both drive the one :class:`AgentSession`.
"""

from __future__ import annotations

import numpy as np
import pytest

from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig
from aicbba_daemon.sim.events import Departure
from aicbba_daemon.sim.simulator import SimConfig, Simulation
from aicbba_daemon.transport.keys import SwarmKeys
from aicbba_daemon.transport.memory import MemoryBus
from aicbba_daemon.transport.wire import Mission, encode_bid, encode_mission

KEYS = SwarmKeys("replay")
PERIOD_S = 0.1


def _decisions(state):
    return (state.y.tobytes(), state.z.tobytes(), state.bundle, state.path, state.bids, state.s[1:].tobytes())


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize("seed, heuristic", [(3, "H2"), (5, "H1"), (8, "H4")])
def test_the_daemon_and_the_simulator_decide_alike_on_one_recorded_sequence(seed: int, heuristic: str) -> None:
    scn = generate("uniform", 5, 14, seed=seed)
    gone, release_at = 3, 6
    cfg = SimConfig(topology="ring", skip_agreeing=True, departures=(Departure(gone, 5, release=1),))
    sim = Simulation(scn.problem, heuristic, cfg, mission="m1")
    recorded = []
    while sim.step():
        recorded.append(([m for m in sim.inboxes[0]], _decisions(sim.sessions[0].state)))
    assert sim.outcome().converged and gone in sim.sessions[0].departed

    bus, clock, rnd = MemoryBus(), Clock(), [0]
    orch = bus.open()
    mission = Mission(
        mission_id="m1",
        scenario=scn.to_json(),
        algorithm="cbba",
        heuristic=heuristic,
        seed=0,
        fault={},
        settle_ms=200.0,
        period_ms=100.0,
        dead_ms=60_000.0,
    )
    orch.serve(KEYS.mission, lambda: encode_mission(mission))
    peers = {k: bus.open() for k in range(1, scn.n_agents)}
    for k, t in peers.items():
        t.declare_token(KEYS.alive(scn.agent_ids[k]))
    daemon = AgentDaemon(
        AgentConfig(id=scn.agent_ids[0], swarm=KEYS.swarm), bus.open(), clock=clock, wall=lambda: (rnd[0] + 0.5) / 1000
    )
    daemon.start()
    try:
        changes = 0
        for r, (inbox, expected) in enumerate(recorded, start=1):
            rnd[0] = r
            clock.t = 100.0 + r * PERIOD_S
            if r == release_at:
                peers.pop(gone).close()  # its token vanishes: the daemon releases it this round
            for msg in inbox:
                peers[msg.sender].put(KEYS.bid(scn.agent_ids[msg.sender]), encode_bid(msg, "m1"))
            daemon.tick(0)
            clock.t += PERIOD_S / 2  # past any gathering wait (a tenth of a period)
            daemon.tick(0)
            got = _decisions(daemon.run_.state)
            assert got == expected, f"round {r}: the daemon decided otherwise than the simulator"
            changes += r > 1 and recorded[r - 2][1][:4] != expected[:4]
        session = daemon.run_.session
        assert session.departed == {gone} and daemon.counters["departures"] == 1
        assert changes >= 2 and not np.any(daemon.run_.state.z == gone)
    finally:
        daemon.transport.close()
        orch.close()
        for t in peers.values():
            t.close()
