"""``swarm run``'s flags as validated :class:`~aicbba_daemon.daemon.config.SwarmOptions`.

The fault flags (``--kill``, ``--restart``, ``--hang``, ``--resume``, ``--partition``, ``--heal``,
``--clock-skew``) are shorthands for a ``--faults FILE`` schedule; both may be given and are
merged. Zenoh's flags (``-m -e -l -c --cfg --no-multicast-scouting``) give the orchestrator its
own session (zenoh's precedence: the file, then the flags, then ``--cfg``). Every problem raises
``ValueError("<flag>: <problem>")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from aicbba_daemon.daemon.checks import check_nonneg
from aicbba_daemon.daemon.config import SwarmOptions, parse_event
from aicbba_daemon.daemon.faultplan import FaultPlan, ProcessEvent, load_fault_plan, parse_partition, parse_skew


def zenoh_options(zenoh: dict[str, Any]) -> Any:
    """A ZenohOptions from the flags, or None when no zenoh flag but ``--connect`` was given."""
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions

    given = {k: v for k, v in zenoh.items() if v not in (None, (), False)}
    if not set(given) - {"connect"}:
        return None  # the classic --connect: a client of those routers, multicast scouting off
    return ZenohOptions(**given)


def swarm_options(
    *,
    faults_file: Path | None,
    kill: Sequence[str] | None,
    restart: Sequence[str] | None,
    hang: Sequence[str] | None,
    resume: Sequence[str] | None,
    partition: Sequence[str] | None,
    heal: Sequence[float] | None,
    clock_skew: Sequence[str] | None,
    zenoh: dict[str, Any],
    linger: float | None,
    **kw: Any,
) -> SwarmOptions:
    """The run's options from the parsed flags (``kw``: the plain SwarmOptions fields)."""
    process = [
        ProcessEvent(t, what, aid)
        for what, specs in (("kill", kill), ("restart", restart), ("hang", hang), ("resume", resume))
        for aid, t in (parse_event(s, what) for s in specs or ())
    ]
    flags = FaultPlan(
        process=tuple(process),
        partitions=tuple(parse_partition(p) for p in partition or ()),
        heals=tuple(check_nonneg(t, "heal") for t in heal or ()),
        clock_skew=tuple(parse_skew(s) for s in clock_skew or ()),
    )
    plan = flags + (load_fault_plan(faults_file) if faults_file is not None else FaultPlan())
    if linger is not None:
        check_nonneg(linger, "linger")
    z = zenoh_options(zenoh)
    return SwarmOptions(
        faults=plan,
        zenoh=z,
        connect=tuple(zenoh.get("connect") or ()) if z is None else (),
        linger_s=linger,
        **kw,
    )
