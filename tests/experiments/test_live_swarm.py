"""``experiment live --drive --swarm``: the driving experiment on real swarms of spawned agent
daemons over Zenoh on loopback; its rows are judged from the swarm (waits, churn, bids heard)."""

from __future__ import annotations

import pytest

from aicbba_daemon.daemon.live_run import churn
from aicbba_daemon.experiments.live_swarm import live_swarm_data


def view(**owners):
    return {"tasks": {t: {"owner": a, "state": "done" if a == "done" else "planned"} for t, a in owners.items()}}


def test_churn_counts_tasks_that_changed_hands_only():
    before = view(t0="a0", t1="a1", t2=None, t3="a2", t4="a0")
    after = view(t0="a0", t1="a0", t2="a1", t3=None, t4="done", e0="a2")
    # t1 moved, t3 lost its owner; t2 found one (not churn), t4 was finished, e0 is the event's
    assert churn(before, after, {"e0"}) == ["t1", "t3"]
    assert churn(before, after, {"e0", "t1"}) == ["t3"]


@pytest.mark.timeout(240)
def test_a_stream_on_a_real_swarm_under_two_policies():
    data = live_swarm_data(3, 6, 1, 2, speed=30.0, rate=2.0, seed=5, heuristics=("H1",), policies=("keep", "full"))
    rows = data["rows"]
    assert [r["policy"] for r in rows] == ["keep", "full"]
    for r in rows:
        assert r["ok"], r["problems"]
        assert r["done"] >= 1 and r["done"] + r["undone"] == 6 + 2 - 0  # 6 tasks, 2 added, none cancelled
        assert r["mean_wait_s"] is not None and r["mean_wait_s"] > 0
        assert r["messages_per_event"] > 0 and r["bytes_per_event"] > r["messages_per_event"]
        assert r["churn_per_event"] >= 0 and r["agree_s_median"] is not None
        assert r["curve"][-1] == pytest.approx(r["banked"], rel=1e-6) and r["banked"] > 0
    assert set(data["metrics"]) == {"H1/keep", "H1/full"}


def test_a_cancel_of_a_task_done_meanwhile_is_dropped_not_a_failure():
    from aicbba_daemon.daemon.live_events import LiveEvent
    from aicbba_daemon.experiments.live_swarm import _row

    evs = [LiveEvent(1.0, "add", [{"id": "e0", "position": [1, 1], "reward": 5}]), LiveEvent(1.0, "cancel", ["t0"])]
    live = {
        "events": [
            {
                "event": "add",
                "t_s": 1.0,
                "agreed": True,
                "elapsed_s": 0.1,
                "churn": ["t1"],
                "bids": 4,
                "bid_bytes": 400,
            },
            {"event": "cancel", "t_s": 1.1, "agreed": False, "why": "id: task 't0' is done (its reward is banked): x"},
        ],
        "done_at": {"t0": 0.5, "e0": 3.0},
        "timeline": [{"t_s": 0.5, "banked": 10.0}, {"t_s": 3.0, "banked": 15.0}],
        "banked": 15.0,
    }
    row = _row(0, "H1", "H1", "keep", ["t0", "t1"], evs, {"problems": [], "live": live})
    assert row["ok"] and row["done"] == 2 and row["undone"] == 1  # t1 never done; t0's cancel dropped
    assert row["mean_wait_s"] == 1.25 and row["churn_per_event"] == 1.0 and row["messages_per_event"] == 4
    live["events"][1]["why"] = "not agreed within 10 s"
    assert not _row(0, "H1", "H1", "keep", ["t0", "t1"], evs, {"problems": [], "live": live})["ok"]
