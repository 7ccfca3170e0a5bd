"""An independent check of a swarm result, written from docs/formats.md ("The problem") alone.

Nothing here uses the project's scoring, model or verdict code: the scenario is read as its JSON
document (``Scenario.to_json()`` or the file), path lengths, energy, capacity, capabilities,
score and conflicts are recomputed with plain arithmetic, and the result's own figures are
compared with them. :func:`check_result` judges the allocation (conflict-free, feasible, the
claimed score and distances right, every agent the campaign left running in the agreed state,
every agent it killed or hung holding nothing); :func:`check_verdict` judges the verdict against
what the fault class must give (exit code, silent and departed agents, components).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: Relative and absolute tolerance of the score and distance comparisons.
TOL = 1e-6


@dataclass(frozen=True)
class Expected:
    """What a run of a fault class must end with.

    ``live``: agents that must be live and in their component's agreed state at the end;
    ``gone``: agents the campaign killed (not restarted) or hung (not resumed), which must hold
    no task; ``components``: the groups the result must name (None: one connected swarm);
    ``named``: the agents whose refused bids (``agents_forged_stamp``, per sender) the verdict's
    warnings must name, with no other suspicious traffic (no honest agent's bid refused).
    """

    exit_code: int
    live: tuple[str, ...]
    gone: tuple[str, ...] = ()
    silent: tuple[str, ...] = ()
    departed: tuple[str, ...] = ()
    components: tuple[tuple[str, ...], ...] | None = None
    named: tuple[str, ...] = ()


def _dist(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(a, b, strict=True)))


def path_length(agent: Mapping[str, Any], positions: Sequence[Sequence[float]]) -> float:
    """D of docs/formats.md ("The problem"): start -> t1 -> ... -> tk, plus tk -> end when the agent has one."""
    points = [agent["start"], *positions] + ([agent["end"]] if agent.get("end") is not None else [])
    return sum(_dist(p, q) for p, q in zip(points, points[1:]))


def _close(a: float, b: float) -> bool:
    return math.isclose(float(a), float(b), rel_tol=TOL, abs_tol=TOL)


def lacking(aid: str, agent: Mapping[str, Any], tasks: Mapping[str, Any], path: Sequence[str]) -> list[str]:
    """One ``infeasible:`` line per task of ``path`` that needs a capability the agent lacks."""
    caps = agent.get("capabilities")
    out = []
    for t in path:
        need = tasks[t].get("requires")
        if need is not None and caps is not None and need not in caps:
            out.append(f"infeasible: {aid} lacks '{need}' for {t}")
    return out


def recompute(scenario: Mapping[str, Any], assignment: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """Score, distances, conflicts and per-agent problems of ``assignment`` under ``scenario``."""
    agents = {a["id"]: a for a in scenario["agents"]}
    tasks = {t["id"]: t for t in scenario["tasks"]}
    problems: list[str] = []
    holders: dict[str, list[str]] = {}
    score = total = 0.0
    for aid, path in assignment.items():
        if aid not in agents:
            problems.append(f"assignment: unknown agent {aid}")
            continue
        agent = agents[aid]
        unknown = [t for t in path if t not in tasks]
        if unknown:
            problems.append(f"assignment: {aid} holds unknown task {unknown[0]}")
            continue
        for t in path:
            holders.setdefault(t, []).append(aid)
        length = path_length(agent, [tasks[t]["position"] for t in path])
        used = float(agent.get("energy_per_distance", 1.0)) * length
        budget = agent.get("energy")
        if budget is not None and used > float(budget) * (1 + 1e-9) + 1e-9:
            problems.append(f"infeasible: {aid} uses {used:.3f} energy of {float(budget):.3f}")
        cap = agent.get("capacity")
        if cap is not None and len(path) > int(cap):
            problems.append(f"infeasible: {aid} holds {len(path)} tasks, capacity {cap}")
        problems += lacking(aid, agent, tasks, path)
        score += sum(float(tasks[t]["reward"]) for t in path) - used
        total += length
    for aid in agents:
        if aid not in assignment:
            problems.append(f"assignment: agent {aid} missing")
            agent = agents[aid]
            total += path_length(agent, [])  # an idle agent with an end still travels start -> end
            score -= float(agent.get("energy_per_distance", 1.0)) * path_length(agent, [])
    conflicts = sorted(t for t, who in holders.items() if len(who) > 1)
    return {
        "score": score,
        "total_distance": total,
        "average_distance": total / max(1, len(agents)),
        "tasks_assigned": len(holders),
        "conflicts": len(conflicts),
        "extra_holdings": sum(len(who) - 1 for who in holders.values()),
        "holders": holders,
        "problems": problems,
    }


def conflicts_within(holders: Mapping[str, Sequence[str]], groups: Iterable[Iterable[str]]) -> list[str]:
    """One ``conflict:`` line per task held more than once inside one group of agents."""
    out = []
    for group in groups:
        members = set(group)
        for t, who in sorted(holders.items()):
            mine = [a for a in who if a in members]
            if len(mine) > 1:
                out.append(f"conflict: {t} held by {', '.join(mine)}")
    return out


def _agreement(result: Mapping[str, Any], expected: Expected) -> list[str]:
    rows = result.get("metrics", {}).get("per_agent", {})
    groups = expected.components or (tuple(expected.live),)
    out = []
    for group in groups:
        digests = set()
        for aid in group:
            if aid not in expected.live:
                continue
            row = rows.get(aid, {})
            if row.get("state") != "live" or not row.get("reported") or not row.get("settled"):
                out.append(
                    f"not agreed: {aid} is {row.get('state', 'absent')}" + ("" if row.get("settled") else ", unsettled")
                )
            else:
                digests.add(row.get("digest"))
        if len(digests) > 1:
            out.append(f"not agreed: {len(digests)} digests among {', '.join(group)}")
    return out


def check_result(scenario: Mapping[str, Any], result: Mapping[str, Any], expected: Expected) -> list[str]:
    """Every way ``result`` is wrong as an allocation of ``scenario`` (empty: it passed)."""
    assignment = result.get("assignment")
    if not isinstance(assignment, Mapping):
        return ["assignment: missing"]
    ours = recompute(scenario, assignment)
    problems = list(ours["problems"])
    # a partitioned swarm allocates within each component: tasks may repeat across components only
    groups = expected.components or ([a["id"] for a in scenario["agents"]],)
    problems += conflicts_within(ours["holders"], groups)
    for key in ("score", "total_distance", "average_distance"):
        if not isinstance(result.get(key), (int, float)) or not _close(result[key], ours[key]):
            problems.append(f"{key}: result says {result.get(key)!r}, recomputed {ours[key]:.6f}")
    if result.get("tasks_assigned") != ours["tasks_assigned"]:
        problems.append(
            f"tasks_assigned: result says {result.get('tasks_assigned')!r}, recomputed {ours['tasks_assigned']}"
        )
    if result.get("conflicts") not in (ours["conflicts"], ours["extra_holdings"]):  # tasks, or extra holdings
        problems.append(f"conflicts: result says {result.get('conflicts')!r}, recomputed {ours['conflicts']}")
    feasible = not any(p.startswith("infeasible") for p in ours["problems"]) and not ours["conflicts"]
    if "feasible" in result and result["feasible"] != feasible:
        problems.append(f"feasible: result says {result['feasible']}, recomputed {feasible}")
    metrics = result.get("metrics", {})
    ttc, wall = metrics.get("time_to_converge_s"), metrics.get("wall_s")
    if ttc is not None and (ttc < 0 or (isinstance(wall, (int, float)) and ttc > wall + TOL)):
        problems.append(f"time_to_converge_s {ttc} outside 0..wall_s {wall}")
    for aid in expected.gone:
        if assignment.get(aid):
            problems.append(f"gone agent {aid} holds {len(assignment[aid])} tasks")
    problems += _agreement(result, expected)
    return problems


def _ids(values: Iterable[str]) -> list[str]:
    return sorted(set(values))


#: The suspicious kind whose per-key counts name the sender of bids refused for forged stamps.
FORGED = "agents_forged_stamp"
#: A previous mission's late traffic: counted, never a warning.
STALE = "stale_mission"


def _named(result: Mapping[str, Any], verdict: Mapping[str, Any], expected: Expected) -> list[str]:
    """The insider named, and only it: in the counters (per sender key) and in the warnings."""
    raw = result.get("metrics", {}).get("suspicious")
    sus: Mapping[str, Any] = raw if isinstance(raw, Mapping) else {}
    out = []
    forged = sus.get(FORGED)
    named = _ids(k for k in (forged if isinstance(forged, Mapping) else {}) if k != "total")
    if named != _ids(expected.named):
        out.append(f"{FORGED} names {named}, expected {_ids(expected.named)}")
    other = sorted(k for k in sus if k not in (FORGED, STALE))
    if other:
        out.append(f"honest traffic refused or suspicious: {', '.join(other)}")
    warnings = [w for w in verdict.get("warnings") or [] if isinstance(w, str)]
    lines = [w for w in warnings if w.startswith(f"suspicious traffic: {FORGED} ")]
    for aid in expected.named:
        if not any(f" {aid} (" in w for w in lines):
            out.append(f"warnings do not name {aid}: {warnings}")
    if len(lines) != len(warnings):
        out.append(f"warnings other than {FORGED}: {[w for w in warnings if w not in lines]}")
    return out


def check_verdict(result: Mapping[str, Any], code: int | None, expected: Expected) -> list[str]:
    """Every way the verdict of ``result`` (and the exit ``code``) differs from ``expected``."""
    raw = result.get("verdict")
    verdict: Mapping[str, Any] = raw if isinstance(raw, Mapping) else {}
    out = []
    if code != expected.exit_code:
        out.append(f"exit {code}, expected {expected.exit_code}")
    if verdict.get("exit_code") != code:
        out.append(f"verdict exit_code {verdict.get('exit_code')} but the run exited {code}")
    if bool(verdict.get("ok")) != (expected.exit_code == 0):
        out.append(f"verdict ok is {verdict.get('ok')}")
    history = result.get("metrics", {}).get("revisions") or []
    if history and history[-1].get("revision") != verdict.get("revision"):
        out.append(
            f"verdict revision {verdict.get('revision')} but the last published is {history[-1].get('revision')}"
        )
    for key in ("silent", "departed"):
        got, want = _ids(verdict.get(key, [])), _ids(getattr(expected, key))
        if got != want:
            out.append(f"{key} {got}, expected {want}")
    if expected.components is not None:
        got_c = {frozenset(g) for g in result.get("components") or []}
        if got_c != {frozenset(g) for g in expected.components}:
            out.append(
                f"components {sorted(sorted(g) for g in got_c)}, expected "
                f"{sorted(sorted(g) for g in expected.components)}"
            )
    elif result.get("components"):
        out.append(f"components {result['components']}, expected one")
    if expected.named:
        out += _named(result, verdict, expected)
    return out
