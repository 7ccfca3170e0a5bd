"""The mission message of the swarm protocol (docs/protocol.md, "mission"): msgpack, checked like
every message (``wirebase``); re-exported by :mod:`.wire`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .wirebase import (
    DEAD_MS,
    HEURISTIC_NAMES,
    MAX_ID_LEN,
    MAX_MISSION_AGENTS,
    MAX_MISSION_BYTES,
    MAX_MISSION_TASKS,
    MAX_ROUNDS,
    MAX_SEED,
    PERIOD_MS,
    SCHEMA_VERSION,
    SETTLE_MS,
    WireError,
    _get,
    _get_int,
    _get_str,
    _pack,
    _unpack,
)

#: A live mission remembers at most this many retired (done or cancelled) task ids.
MAX_RETIRED = 4096


@dataclass(frozen=True, kw_only=True)
class Mission:
    """What the orchestrator publishes: the scenario, the heuristic policy and the seed.

    ``heuristic`` is ``H1``..``H4`` or ``auto`` (each agent then selects it with the learned model).
    ``fault`` carries the fault-injection and topology settings, applied by each receiver.
    Timing bounds (ms, checked by :func:`decode_mission`): ``period_ms`` in :data:`PERIOD_MS`,
    ``settle_ms`` in :data:`SETTLE_MS`, ``dead_ms`` in :data:`DEAD_MS` and >= 3 periods.
    A live mission's child (``aicbba task add`` / ``cancel``, docs/live.md) names its ``parent``
    mission, a ``revision`` one above the parent's, every task id ``retired`` over the mission's
    life (never used again) and the ``replan`` policy agents on the parent carry their state by.
    A mission agents derived when newcomers joined (docs/live.md, "Agents join") names the agents
    ``joined`` since its ``parent``: the scenario's last agents, sorted by id. ``improve``: the
    agents run the improvement phase once they agree (docs/protocol.md, "The improvement phase").
    """

    mission_id: str
    scenario: dict[str, Any]
    algorithm: str = "cbba"
    heuristic: str = "H2"
    seed: int = 0
    fault: dict[str, Any] = field(default_factory=dict)
    settle_ms: float = 100.0
    period_ms: float = 100.0
    dead_ms: float = 1000.0
    parent: str = ""
    revision: int = 0
    retired: tuple[str, ...] = ()
    replan: str = "keep"
    joined: tuple[str, ...] = ()
    improve: bool = False


#: Replan policies of a child mission (docs/live.md): ``keep``, ``last:N`` (N in 1..700), ``full``.
REPLAN_DEFAULT = "keep"


def check_replan(value: str, field: str = "replan") -> str:
    """``value`` if it names a replan policy, else ValueError naming ``field``."""
    if value in ("keep", "full"):
        return value
    head, sep, n = value.partition(":")
    if head == "last" and sep and n.isdigit() and 1 <= int(n) <= MAX_MISSION_TASKS:
        return value
    raise ValueError(f"{field}: must be keep, full or last:N with N in 1..{MAX_MISSION_TASKS} (got '{value}')")


def encode_mission(m: Mission) -> bytes:
    """The msgpack form of a mission."""
    obj = {
        "v": SCHEMA_VERSION,
        "kind": "mission",
        "mission": m.mission_id,
        "scenario": m.scenario,
        "algorithm": m.algorithm,
        "heuristic": m.heuristic,
        "seed": int(m.seed),
        "fault": m.fault,
        "settle_ms": float(m.settle_ms),
        "period_ms": float(m.period_ms),
        "dead_ms": float(m.dead_ms),
        "parent": m.parent,
        "revision": int(m.revision),
        "retired": list(m.retired),
        "replan": m.replan,
    }
    if m.joined:
        obj["joined"] = list(m.joined)
    if m.improve:
        obj["improve"] = True
    return _pack(obj, MAX_MISSION_BYTES)


def _ms(obj: dict[str, Any], key: str, lo: float, hi: float) -> float:
    val = float(_get(obj, key, (int, float)))
    if not (math.isfinite(val) and lo <= val <= hi):
        raise WireError(f"{key}: {val!r} out of range {lo:g}..{hi:g} ms")
    return val


def decode_mission(data: bytes) -> Mission:
    """Validate and decode a mission (the scenario itself is validated by the model loader, the
    fault settings by the agent that applies them)."""
    obj = _unpack(data, "mission", MAX_MISSION_BYTES)
    algorithm = _get_str(obj, "algorithm")
    if algorithm not in ("cbba", "ai-cbba"):
        raise WireError(f"algorithm: unknown '{algorithm}'")
    heuristic = _get_str(obj, "heuristic")
    if heuristic not in HEURISTIC_NAMES + ("auto",):
        raise WireError(f"heuristic: unknown '{heuristic}'")
    scenario = _get(obj, "scenario", dict)
    for key, cap in (("tasks", MAX_MISSION_TASKS), ("agents", MAX_MISSION_AGENTS)):
        if isinstance(scenario.get(key), list) and len(scenario[key]) > cap:
            raise WireError(f"scenario: more than {cap} {key} (the agent daemons' limit)")
    period = _ms(obj, "period_ms", *PERIOD_MS)
    settle = _ms(obj, "settle_ms", *SETTLE_MS)
    dead = _ms(obj, "dead_ms", max(DEAD_MS[0], 3 * period), DEAD_MS[1])
    retired = obj.get("retired", [])
    if not isinstance(retired, list) or len(retired) > MAX_RETIRED:
        raise WireError(f"retired: must be a list of at most {MAX_RETIRED} task ids")
    if not all(isinstance(t, str) and 0 < len(t) <= MAX_ID_LEN for t in retired):
        raise WireError(f"retired: task ids must be strings of 1..{MAX_ID_LEN} characters")
    joined = obj.get("joined", [])
    if not isinstance(joined, list) or len(joined) > MAX_MISSION_AGENTS:
        raise WireError(f"joined: must be a list of at most {MAX_MISSION_AGENTS} agent ids")
    if not all(isinstance(a, str) and 0 < len(a) <= MAX_ID_LEN for a in joined) or joined != sorted(set(joined)):
        raise WireError(f"joined: agent ids must be distinct strings of 1..{MAX_ID_LEN} characters, sorted")
    agents = scenario.get("agents")
    if joined and (
        not isinstance(agents, list)
        or [a.get("id") if isinstance(a, dict) else None for a in agents[-len(joined) :]] != joined
    ):
        raise WireError("joined: must name the scenario's last agents, in order")
    improve = obj.get("improve", False)
    if not isinstance(improve, bool):
        raise WireError(f"improve: expected bool, got {type(improve).__name__}")
    try:
        replan = check_replan(_get_str(obj, "replan") if "replan" in obj else REPLAN_DEFAULT)
    except WireError:
        raise
    except ValueError as exc:
        raise WireError(str(exc)) from None
    return Mission(
        mission_id=_get_str(obj, "mission"),
        scenario=scenario,
        algorithm=algorithm,
        heuristic=heuristic,
        seed=_get_int(obj, "seed", 0, MAX_SEED),
        fault=_get(obj, "fault", dict),
        settle_ms=settle,
        period_ms=period,
        dead_ms=dead,
        parent=_get_str(obj, "parent") if "parent" in obj else "",
        revision=_get_int(obj, "revision", 0, MAX_ROUNDS) if "revision" in obj else 0,
        retired=tuple(retired),
        replan=replan,
        joined=tuple(joined),
        improve=improve,
    )
