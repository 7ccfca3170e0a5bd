"""The result of a swarm run: the contract's document, with convergence metrics and per-agent figures.

Times are on the orchestrator's clock: ``time_to_converge_s`` runs from the mission's publication
to the moment the last agent's state last changed (each status says how long ago, on the agent's
own clock, so no clock synchronisation is needed); ``time_to_detect_s`` adds the quiet period
after which the orchestrator saw every agent settled. Counters of a killed agent are its last
report; a restarted agent's counters restart from zero.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from ..core.model import Scenario
from ..core.scoring import make_result
from .config import SwarmOptions

SUMMED = ("bids_sent", "bytes_sent", "dropped", "duplicated", "status_sent", "status_bytes", "invalid",
          "filtered", "repeats", "departures", "heuristic_mismatches")


def _per_agent(scn: Scenario, monitor: Any, live: set[int], now: float) -> dict[str, dict[str, Any]]:
    out = {}
    for i, aid in enumerate(scn.agent_ids):
        st = monitor.history.get(i)
        last = monitor.statuses.get(i)
        row: dict[str, Any] = {"alive": i in live, "reported": st is not None}
        if st is not None:
            row.update(digest=st.digest, settled=st.settled, rounds=st.rounds, heuristic=st.heuristic,
                       tasks=len(st.path), **{k: int(st.counters.get(k, 0)) for k in SUMMED})
        if last is not None:
            row["last_report_s_ago"] = round(now - last[1], 4)
        out[aid] = row
    return out


def _heuristic(rows: dict[str, dict[str, Any]], opts: SwarmOptions) -> str | None:
    used = {r["heuristic"] for r in rows.values() if r.get("alive") and "heuristic" in r}
    if len(used) == 1:
        return used.pop()
    return "mixed" if used else (None if opts.heuristic == "auto" else opts.heuristic)


def collect_result(scn: Scenario, opts: SwarmOptions, monitor: Any, run: Any, converged: bool,
                   now: float) -> dict[str, Any]:
    """The result document of a swarm run (see the module docstring for the timings)."""
    snap = run.snapshot or monitor.snapshot()
    live = snap.live
    paths = [list(monitor.statuses[i][0].path) if i in live and i in monitor.statuses else []
             for i in range(scn.n_agents)]
    rows = _per_agent(scn, monitor, live, now)
    digests = Counter(r["digest"] for r in rows.values() if r["alive"] and "digest" in r)
    agree = digests.most_common(1)[0][1] / max(1, len(live)) if digests else 0.0
    totals = {k: sum(r.get(k, 0) for r in rows.values()) for k in SUMMED}
    metrics: dict[str, Any] = {
        "rounds": max((r.get("rounds", 0) for r in rows.values()), default=0),
        "messages_sent": totals["bids_sent"], "bytes_sent": totals["bytes_sent"],
        "messages_dropped": totals["dropped"], "messages_duplicated": totals["duplicated"],
        "status_messages": totals["status_sent"], "status_bytes": totals["status_bytes"],
        "invalid_messages": totals["invalid"] + monitor.invalid, "departures_seen": totals["departures"],
        "heuristic_mismatches": totals["heuristic_mismatches"],
        "agreement": round(agree, 4), "distinct_digests": len(digests), "live_agents": len(live),
        "startup_s": round(run.t_alive - run.t_spawn, 4), "wall_s": round(now - run.t_publish, 4),
        "time_to_detect_s": round(now - run.t_publish, 4) if converged else None,
        "time_to_converge_s": round(snap.converged_at - run.t_publish, 4) if converged else None,
        "events": [{"t_s": round(t - run.t_publish, 4), "what": w, "agent": a} for t, w, a in run.events],
        "per_agent": rows,
    }
    if run.events and converged:
        metrics["reconverge_s"] = round(snap.converged_at - run.events[-1][0], 4)
        metrics["redetect_s"] = round(now - run.events[-1][0], 4)
    extra = {"swarm": monitor.keys.swarm, "topology": opts.topology, "interrupted": run.interrupted,
             "connected": len(snap.groups) <= 1,
             "faults": {k: getattr(opts, k) for k in ("drop", "latency_ms", "jitter_ms", "duplicate")}}
    if len(snap.groups) > 1:
        extra["components"] = [[scn.agent_ids[i] for i in g] for g in snap.groups]
    return make_result(scn, opts.algorithm, _heuristic(rows, opts), paths, converged=converged,
                       metrics=metrics, extra=extra)
