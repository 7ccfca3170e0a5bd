"""``aicbba experiment live --drive SPEED --swarm``: the driving experiment on real swarms
(docs/live.md, "Live experiments").

The same streams as in process (``live.stream``: one new task an event, every fourth also a
cancel; event k at ``(k + 1) / rate`` seconds), each run for each heuristic and replan policy
on a fresh swarm of spawned agent daemons over Zenoh on loopback: the first mission to its
agreed result, then a live run (``daemon/live_run.py``) whose robots drive at ``speed`` units a
second of real time while the events arrive. Everything is measured from the swarm itself: the
reward banked over time and each task's wait from its add to its robot's confirmed done (the
driver's), churn per task event (owners in the live view before the event and at the agreement
after it), and the bids the agents put between an event and that agreement, counted by the
experiment's own subscriber (messages and bytes per event). A run is ok when every event agreed
and the live run saw no violation of the live rules. The rows have the in-process rows' columns
(``rounds_per_event`` is None: a real swarm has no global rounds), so the same summary and plot
apply.
"""

from __future__ import annotations

import secrets
import statistics
import threading
from collections.abc import Callable, Sequence
from typing import Any

from ..core.generate import generate
from ..daemon.config import SwarmOptions
from ..daemon.live_events import LiveEvent
from ..daemon.live_run import LiveRun
from ..daemon.orchestrator import Swarm
from .live import stream
from .live_drive import _curve, pick, summarize, wait_stats


class BidCounter:
    """Bids put by the agents of a swarm, as the experiment's own session hears them."""

    def __init__(self) -> None:
        self.messages = self.bytes = 0
        self._lock = threading.Lock()

    def __call__(self, key: str, payload: bytes) -> None:
        with self._lock:
            self.messages += 1
            self.bytes += len(payload)


def _events(seed: int, task_ids: Sequence[str], events: int, rate: float, policy: str) -> list[LiveEvent]:
    out: list[LiveEvent] = []
    for k, (add, cancel) in enumerate(stream(seed, task_ids, events)):
        at = (k + 1) / rate
        out.append(LiveEvent(at, "add", [t.to_json() for t in add], replan=policy, index=len(out)))
        if cancel:
            out.append(LiveEvent(at, "cancel", list(cancel), replan=policy, index=len(out)))
    return out


def run_stream(
    scn: Any, heuristic: str, policy: str, events: list[LiveEvent], speed: float, seed: int, timeout_s: float
) -> dict[str, Any]:
    """One stream under one heuristic and policy on a fresh swarm: the live run and the bids heard."""
    name = f"live-swarm-{seed}-{secrets.token_hex(3)}"
    opts = SwarmOptions(
        swarm=name, seed=seed, heuristic=heuristic, timeout_s=timeout_s, progress=False, startup_timeout_s=60.0
    )
    bids = BidCounter()
    with Swarm(scn.agent_ids, opts) as swarm:
        result, code = swarm.run(scn, opts)
        if code != 0:
            return {"problems": [f"the first result exited {code}"], "live": {}, "bids": bids}
        assert swarm.transport is not None
        swarm.transport.subscribe(swarm.keys.bid("*"), bids)
        live = CountedRun(bids, swarm, tuple(events), speed, timeout_s).run()
    return {"problems": list(live["violations"]), "live": live, "bids": bids}


class CountedRun(LiveRun):
    """A live run whose event rows also give the bids put from each event's start to its agreement."""

    def __init__(self, bids: BidCounter, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.bids = bids

    def apply(self, ev: LiveEvent) -> dict[str, Any]:
        m0, b0 = self.bids.messages, self.bids.bytes
        row = super().apply(ev)
        return {**row, "bids": self.bids.messages - m0, "bid_bytes": self.bids.bytes - b0}


def live_swarm_data(
    n: int,
    m: int,
    streams: int,
    events: int,
    *,
    speed: float,
    rate: float,
    seed: int = 0,
    family: str = "uniform",
    heuristics: Sequence[str] = ("H1",),
    policies: Sequence[str] = ("keep", "full"),
    timeout_s: float = 30.0,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Rows per stream, heuristic and policy; metrics per heuristic and policy (see the module doc)."""
    rows: list[dict[str, Any]] = []
    for s in range(streams):
        scn = generate(family, n, m, seed=seed + s)
        for h in heuristics:
            chosen = pick(h, scn)
            for policy in policies:
                evs = _events(seed + s, scn.task_ids, events, rate, policy)
                out = run_stream(scn, chosen, policy, evs, speed, seed + s, timeout_s)
                rows.append(_row(s, h, chosen, policy, scn.task_ids, evs, out))
                if progress:
                    progress(1)
    return {"rows": rows, "metrics": summarize(rows)}


def _dropped(row: dict[str, Any]) -> bool:
    """A cancel of a task its robot finished meanwhile: refused, as it must be (a done task cannot
    be cancelled), and dropped from the stream as in process."""
    return row["event"] == "cancel" and "is done" in str(row.get("why", ""))


def _row(
    s: int, h: str, chosen: str, policy: str, task_ids: Sequence[str], evs: list[LiveEvent], out: dict[str, Any]
) -> dict[str, Any]:
    live = out["live"]
    ev_rows = live.get("events", [])
    arrived = dict.fromkeys(task_ids, 0.0)  # the mission's tasks are there from the start, as in process
    arrived |= {t["id"]: r.get("t_s", 0.0) for ev, r in zip(evs, ev_rows) if ev.kind == "add" for t in ev.args}
    for ev, r in zip(evs, ev_rows):
        if ev.kind == "cancel" and r["agreed"]:  # a refused cancel (its task was done) leaves it
            for t in ev.args:
                arrived.pop(t, None)
    done_at = live.get("done_at", {})
    adds = [r for ev, r in zip(evs, ev_rows) if ev.kind == "add"]
    k = max(1, len(adds))
    timeline = live.get("timeline", [])
    t_end = timeline[-1]["t_s"] if timeline else 0.0
    unagreed = [r for r in ev_rows if not r["agreed"] and not _dropped(r)]
    problems = list(out["problems"]) + [f"event {r['event']} not agreed: {r.get('why', '')}" for r in unagreed]
    agree = [r["elapsed_s"] for r in adds if "elapsed_s" in r]
    return {
        "stream": s,
        "heuristic": h,
        "chosen": chosen,
        "policy": policy,
        "banked": round(float(live.get("banked") or 0.0), 4),
        "done": len(done_at),
        "undone": len([t for t in arrived if t not in done_at]),
        **wait_stats(done_at[t] - arrived[t] for t in arrived if t in done_at),
        "churn_per_event": round(sum(len(r.get("churn", [])) for r in ev_rows) / k, 4),
        "rounds_per_event": None,
        "messages_per_event": round(sum(r.get("bids", 0) for r in ev_rows) / k, 1),
        "bytes_per_event": round(sum(r.get("bid_bytes", 0) for r in ev_rows) / k, 1),
        "agree_s_median": round(statistics.median(agree), 4) if agree else None,
        "t_end_s": round(float(t_end), 4),
        "ok": not problems and bool(live),
        "problems": problems[:3],
        "curve": _curve([(p["t_s"], p["banked"]) for p in timeline] or [(0.0, 0.0)], float(t_end)),
    }
