"""The result of a swarm run: the contract's document, derived from the agreed state, with its verdict.

The assignment is each live agent's verified path (the monitor accepted only paths that hold
exactly the tasks the agent's own winners give it, in a feasible order); within an agreed
component every member holds the same winners, so the component's paths cannot conflict. The
verdict (docs/formats.md, Verdict and exit codes) is derived from the snapshot, never from what agents claim.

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
from ..core.scoring import evaluate, make_result, path_problems
from ..core.verdict import make_verdict
from .config import SwarmOptions
from .phasing import KINDS, static_reason

SUMMED = (
    "bids_sent",
    "bytes_sent",
    "beats_sent",
    "beat_bytes",
    "dropped",
    "duplicated",
    "status_sent",
    "status_bytes",
    "invalid",
    "filtered",
    "repeats",
    "departures",
    "heuristic_mismatches",
    "stale_mission",
    "stalls",
)
#: Agent counters that point at traffic no well-behaved swarm sends (summed into ``suspicious``).
SUSPICIOUS_AGENT = (
    "invalid_bid",
    "invalid_mission",
    "invalid_assignment",
    "rate_limited_bid",
    "forged_sender",
    "forged_stamp",
    "oversize",
    "foreign_mission",
    "invalid_phase",
)
#: Suspicious agent counters whose per-key form names the culprit: the sender of the refused
#: bids (``forged_stamp``, see docs/protocol.md "Stamp bound"), the id another daemon bids as
#: (``twin_bid``, "One daemon per id"). Summed per key into ``agents_<kind>``.
SUSPICIOUS_NAMED = ("forged_stamp", "twin_bid")


#: The improvement-phase counters a per-agent row carries (docs/protocol.md, "Counters").
PHASE_ROW = (
    "phases",
    "phase_rounds",
    "phase_ms",
    "phase_cpu_ms",
    "phase_sent",
    "phase_timeouts",
    "phase_aborted",
    "phase_released",
    "phase_apart",
    "phase_refused",
)


#: The reason when no agent ever reported on the mission although their tokens are live.
NOT_ACCEPTED = (
    "mission not accepted: no agent reported on mission {mission} though their tokens are live "
    "(a router's access control drops the mission and the statuses of any identity but the "
    "orchestrator's: give -c DIR/orchestrator.json5)"
)


def _per_agent(scn: Scenario, monitor: Any, snap: Any, now: float) -> dict[str, dict[str, Any]]:
    out = {}
    for i, aid in enumerate(scn.agent_ids):
        judged = snap.statuses.get(i)  # the status the verdict was judged on, else its last one
        st = judged[0] if judged is not None else monitor.history.get(i)
        last = monitor.statuses.get(i)
        state = "live" if i in snap.live else ("silent" if i in snap.silent else "departed")
        row: dict[str, Any] = {"alive": i in snap.live, "state": state, "reported": st is not None}
        if st is not None:
            row.update(
                digest=st.digest,
                settled=st.settled,
                rounds=st.rounds,
                heuristic=st.heuristic,
                tasks=len(st.path),
                **{k: int(st.counters.get(k, 0)) for k in (*SUMMED, "beat_gap_max_ms")},
            )
            phase = {k: int(v) for k, v in st.counters.items() if k in PHASE_ROW}
            if phase:
                row["phase"] = phase
        if last is not None:
            row["last_report_s_ago"] = round(now - last[1], 4)
        out[aid] = row
    return out


def _heuristic(rows: dict[str, dict[str, Any]], opts: SwarmOptions) -> str | None:
    used = {r["heuristic"] for r in rows.values() if r.get("alive") and "heuristic" in r}
    if len(used) == 1:
        return used.pop()
    return "mixed" if used else (None if opts.heuristic == "auto" else opts.heuristic)


def suspicious_traffic(monitor: Any, scn: Scenario) -> dict[str, dict[str, int]]:
    """Refused or throttled traffic by kind: the monitor's per agent key, and what the agents saw."""
    out: dict[str, dict[str, int]] = {}
    for key, n in sorted(monitor.suspicious.items()):
        kind, _, aid = key.partition(":")
        out.setdefault(kind, {})[aid] = int(n)
    seen: Counter[str] = Counter()
    for st in monitor.history.values():
        for kind in SUSPICIOUS_AGENT:
            seen[kind] += int(st.counters.get(kind, 0))
    for kind, n in seen.items():
        if n:
            out.setdefault(f"agents_{kind}", {})["total"] = n
    named: Counter[str] = Counter()
    for st in monitor.history.values():
        for name, n in st.counters.items():
            kind, _, chunk = name.partition("/")
            if kind in SUSPICIOUS_NAMED and chunk:
                named[f"{kind}/{chunk}"] += int(n)
    for name, n in sorted(named.items()):
        kind, _, chunk = name.partition("/")
        out.setdefault(f"agents_{kind}", {})[chunk] = n
    return out


def _warnings(suspicious: dict[str, dict[str, int]]) -> list[str]:
    return [
        f"suspicious traffic: {kind} " + ", ".join(f"{a} ({n})" for a, n in sorted(per.items()))
        for kind, per in suspicious.items()
        if kind != "stale_mission"
    ]


def derive_paths(scn: Scenario, monitor: Any, snap: Any) -> list[list[int]]:
    """Each live agent's latest verified path; silent and departed agents hold nothing."""
    return [
        list(monitor.statuses[i][0].path) if i in snap.live and i in monitor.statuses else []
        for i in range(scn.n_agents)
    ]


def verdict_of(
    scn: Scenario,
    monitor: Any,
    snap: Any,
    paths: list[list[int]],
    revision: int,
    timed_out: bool,
    suspicious: dict[str, dict[str, int]] | None = None,
    interrupted: str | None = None,
    superseded: str | None = None,
) -> dict[str, Any]:
    """The verdict of ``paths`` under ``snap`` (see :func:`aicbba_daemon.core.verdict.make_verdict`);
    ``suspicious`` is :func:`suspicious_traffic`, computed here when not given; ``interrupted``
    names the signal that stopped the run (its reason then, not the timeout)."""
    held = [j for path in paths for j in path]
    feasible = not any(path_problems(scn.problem, i, path) for i, path in enumerate(paths))  # conflicts apart
    ids = scn.agent_ids
    reasons = ["timeout: no agreement within the timeout"] if timed_out and not snap.agreed else []
    if interrupted is not None:
        reasons = [f"interrupted by {interrupted}"]
    if superseded is not None:  # the agents are busy with another mission, not silent
        reasons = [f"superseded by mission {superseded}"]
    missing = [ids[i] for i in snap.live if i not in monitor.statuses]
    silent = [ids[i] for i in snap.silent]
    if not monitor.statuses and (missing or silent) and not interrupted and superseded is None:
        # tokens are live but nobody ever reported on this mission: it never reached them, or
        # their statuses never reached us (a router's access control does both to an identity
        # that is not the orchestrator's)
        mission = getattr(monitor.mission, "mission_id", "?")
        reasons = [NOT_ACCEPTED.format(mission=mission), *reasons]
        missing, silent = sorted({*missing, *silent}), []
    return make_verdict(
        converged=snap.converged,
        agreed_per_component=snap.agreed,
        conflicts=len(held) - len(set(held)),  # every extra claim of a task, as evaluate counts them
        feasible=feasible,
        components=max(1, len(snap.groups)),
        silent=[] if superseded is not None else silent,
        departed=[ids[i] for i in snap.departed],
        missing=missing,
        revision=revision,
        reasons=reasons,
        warnings=_warnings(suspicious if suspicious is not None else suspicious_traffic(monitor, scn)),
        interrupted=interrupted,
    )


def improve_metrics(scn: Scenario, opts: SwarmOptions, monitor: Any, snap: Any, paths: list[list[int]]) -> Any:
    """``metrics.improve`` (docs/formats.md) from the live agents' statuses: the phase's rounds
    (the most any agent took), messages (every agent's phase puts), moves and gain (of one agent
    of the agreed state: all compute the same), the score after recomputed from ``paths`` and
    the score before as that less the gain; None when the run had no phase, ``{"skipped": why}``
    when none ran."""
    if not opts.improve:
        return None
    why = static_reason(monitor.mission) if monitor.mission is not None else None
    if why is not None:
        return {"skipped": why}
    ran = [monitor.statuses[i][0] for i in sorted(snap.live) if i in monitor.statuses]
    ran = [st for st in ran if "phase_rounds" in st.counters]
    if not ran:
        return {"skipped": "the swarm did not agree on a state to improve"}
    after = evaluate(scn.problem, paths).score
    one = Counter(ran[0].counters)
    return {
        "score_before": after - one["phase_gain_micro"] / 1e6,
        "score_after": after,
        "rounds": max(int(st.counters.get("phase_rounds", 0)) for st in ran),
        "messages_sent": sum(int(st.counters.get("phase_sent", 0)) for st in monitor.history.values()),
        "moves": {k: int(one[f"phase_moves_{k}"]) for k in KINDS},
        "wall_s": max(int(st.counters.get("phase_ms", 0)) for st in ran) / 1000.0,
        "cpu_s": sum(int(st.counters.get("phase_cpu_ms", 0)) for st in ran) / 1000.0,
        "phases": max(int(st.counters.get("phases", 0)) for st in ran),
        "timeouts": sum(int(st.counters.get("phase_timeouts", 0)) for st in ran),
    }


def collect_result(
    scn: Scenario, opts: SwarmOptions, monitor: Any, run: Any, converged: bool, now: float
) -> dict[str, Any]:
    """The result document of a swarm run (see the module docstring for the timings)."""
    snap = run.snapshot or monitor.snapshot()
    paths = derive_paths(scn, monitor, snap)
    rows = _per_agent(scn, monitor, snap, now)
    digests = Counter(r["digest"] for r in rows.values() if r["alive"] and "digest" in r)
    agree = digests.most_common(1)[0][1] / max(1, len(snap.live)) if digests else 0.0
    totals = {k: sum(r.get(k, 0) for r in rows.values()) for k in SUMMED}
    done = converged and snap.converged_at is not None
    suspicious = suspicious_traffic(monitor, scn)
    metrics: dict[str, Any] = {
        "rounds": max((r.get("rounds", 0) for r in rows.values()), default=0),
        "messages_sent": totals["bids_sent"],
        "bytes_sent": totals["bytes_sent"],
        "messages_dropped": totals["dropped"],
        "messages_duplicated": totals["duplicated"],
        "status_messages": totals["status_sent"],
        "status_bytes": totals["status_bytes"],
        "beat_messages": totals["beats_sent"],
        "beat_bytes": totals["beat_bytes"],
        "beat_gap_max_ms": max((r.get("beat_gap_max_ms", 0) for r in rows.values()), default=0),
        "invalid_messages": totals["invalid"] + monitor.invalid - monitor.suspicious_of("stale_mission"),
        "stale_mission_messages": totals["stale_mission"] + monitor.suspicious_of("stale_mission"),
        "suspicious": suspicious,
        "departures_seen": totals["departures"],
        "stalls": totals["stalls"],
        "heuristic_mismatches": totals["heuristic_mismatches"],
        "agreement": round(agree, 4),
        "distinct_digests": len(digests),
        "live_agents": len(snap.live),
        "startup_s": round(run.t_alive - run.t_spawn, 4),
        "wall_s": round(now - run.t_publish, 4),
        "time_to_detect_s": round(now - run.t_publish, 4) if done else None,
        "time_to_converge_s": round(max(0.0, snap.converged_at - run.t_publish), 4) if done else None,
        "events": [{"t_s": round(t - run.t_publish, 4), "what": w, "agent": a} for t, w, a in run.events],
        "revisions": list(run.revisions),
        "per_agent": rows,
    }
    improved = improve_metrics(scn, opts, monitor, snap, paths)
    if improved is not None:
        metrics["improve"] = improved
    if run.events and done:
        metrics["reconverge_s"] = round(snap.converged_at - run.events[-1][0], 4)
        metrics["redetect_s"] = round(now - run.events[-1][0], 4)
    stop = run.interrupted_by if run.interrupted else None
    verdict = verdict_of(
        scn,
        monitor,
        snap,
        paths,
        run.revision,
        timed_out=not converged,
        suspicious=suspicious,
        interrupted=stop,
        superseded=getattr(run, "superseded_by", None),
    )
    extra = {
        "swarm": monitor.keys.swarm,
        "topology": opts.topology,
        "interrupted": run.interrupted,
        **({"interrupted_by": run.interrupted_by} if run.interrupted else {}),
        **({"superseded_by": run.superseded_by} if getattr(run, "superseded_by", None) else {}),
        "connected": len(snap.groups) <= 1,
        "verdict": verdict,
        "faults": {k: getattr(opts, k) for k in ("drop", "latency_ms", "jitter_ms", "duplicate")},
    }
    if len(snap.groups) > 1:
        extra["components"] = [[scn.agent_ids[i] for i in g] for g in snap.groups]
    return make_result(
        scn, opts.algorithm, _heuristic(rows, opts), paths, converged=snap.converged, metrics=metrics, extra=extra
    )
