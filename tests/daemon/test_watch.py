"""Which agents a published result still waits on (``daemon/watch.py``), pure."""

from __future__ import annotations

from aicbba_daemon.daemon.monitor import Snapshot
from aicbba_daemon.daemon.watch import RunState, awaited, killed


def test_killed_agents_are_not_awaited_but_cut_off_ones_are():
    """An agent the schedule killed does not come back (unless restarted after); a departed agent
    nobody killed (behind a dead relay, hung past the lease) and a silent one may: the
    orchestrator lingers for them."""
    index = {"a0": 0, "a1": 1, "a2": 2, "a3": 3}
    events = [(1.0, "kill", "a1"), (1.0, "kill", "a2"), (2.0, "restart", "a2"), (3.0, "kill", "relay-router")]
    run = RunState(events=events)
    gone = killed(run, index)
    assert gone == {1}
    snap = Snapshot(live={0}, reported=1, settled=1, digests=1, converged=True, silent={3}, departed={1, 2})
    assert awaited(snap, gone) == {2, 3}
    assert awaited(Snapshot(live={0, 2}, reported=2, settled=2, digests=1, converged=True, departed={1}), gone) == set()
