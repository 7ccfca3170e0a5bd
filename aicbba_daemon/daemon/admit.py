"""A received bid's way into a mission run (docs/protocol.md, "bid"): the partition and repeat
checks, decoding against the key, the stamp bound, the topology filter, then the fault injector."""

from __future__ import annotations

from collections import Counter

from ..transport.deltas import decode_any
from ..transport.keys import SwarmKeys
from .mission import MissionRun
from .refusals import ForgedSender, ForgedStamp


def admit_bid(run: MissionRun, key: str, payload: bytes, now: float, clock_ms: int, counters: Counter[str]) -> None:
    """A bid arrived on ``key`` at ``now`` (``clock_ms``: the skewed wall-clock ms): on this side
    of a partition it is the sender's heartbeat; a repeat of the last delivered one is skipped
    undecoded; others are decoded, checked against the key (a forged sender is refused), held to
    the stamp bound (a bid claiming another agent's stamp past it is refused, see
    :meth:`~aicbba_daemon.session.session.AgentSession.admit`), filtered by topology and passed to
    the fault injector (a delta is applied to its sender's base first: :meth:`MissionRun.rebuild`)."""
    k = run.scn.agent_index.get(SwarmKeys.last_chunk(key))
    if k is None or k == run.index:
        return
    session = run.session
    if not session.hears(k):
        counters["partitioned"] += 1
        return
    if session.repeat(k, payload):
        session.beat(k, now)
        counters["repeats"] += 1
        return
    got = decode_any(payload, mission=run.mission.mission_id, n_agents=run.scn.n_agents, n_tasks=run.scn.n_tasks)
    if got.sender != k:
        raise ForgedSender(f"sender: index {got.sender} does not match key '{key}'")
    session.beat(k, now)
    counters["bids_received"] += 1
    full, base = run.rebuild(got, counters)
    if full is None:
        return
    msg, res = session.admit(full, now, clock_ms)
    if res is not None and res.culprit is not None:
        who = run.scn.agent_ids[res.culprit]
        raise ForgedStamp(f"s: stamp {res.claimed} of agent '{who}' is past its bound {res.bound}")
    if k not in session.neighbors:
        counters["filtered"] += 1
        return
    run.enqueue(msg, payload, now, counters, base=base)
