"""The verdict of an allocation run: whether its result can be trusted, and the exit code.

A verdict is derived from checks on the result (agreement, conflicts, feasibility, who took
part), never taken on any agent's word. Exit codes (docs/formats.md, docs/cli.md):

==== =====================================================================================
code meaning
==== =====================================================================================
0    converged, conflict-free, feasible, one component, every agent agreed or departed
1    not converged, conflicting or infeasible
2    bad input (file, field or flag); raised before any run, never part of a verdict
3    converged per component, but partitioned or with silent agents
4    the result could not be written to ``--out`` (it went to stdout; the run itself is judged
     by the verdict in it)
129  interrupted by SIGHUP (the result says ``interrupted: true``)
130  interrupted by SIGINT, Ctrl-C (the result says ``interrupted: true``)
143  interrupted by SIGTERM (the result says ``interrupted: true``)
==== =====================================================================================
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_DEGRADED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_NOT_WRITTEN = 4
#: Exit code of a run interrupted by each signal (the shell's 128 + signal number).
INTERRUPT_EXITS = {"SIGINT": 130, "SIGHUP": 129, "SIGTERM": 143}


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal other than SIGINT (SIGTERM, SIGHUP): handled like Ctrl-C, a
    partial result, with ``signal`` (its name) deciding the exit code (:data:`INTERRUPT_EXITS`)."""

    def __init__(self, signal: str) -> None:
        super().__init__(signal)
        self.signal = signal


def _ids(values: Iterable[str]) -> list[str]:
    return sorted(set(values))


def make_verdict(
    *,
    converged: bool,
    conflicts: int,
    feasible: bool,
    components: int = 1,
    agreed_per_component: bool | None = None,
    silent: Iterable[str] = (),
    departed: Iterable[str] = (),
    missing: Iterable[str] = (),
    revision: int = 0,
    reasons: Iterable[str] = (),
    warnings: Iterable[str] = (),
    interrupted: str | None = None,
) -> dict[str, Any]:
    """The verdict object of a result.

    ``converged`` is global agreement of every live agent (one component); when it is false,
    ``agreed_per_component`` says whether each component agreed on its own (exit 3 rather than
    1 when the only faults are the partition or silent agents). ``missing`` are scenario agents
    that neither agreed nor departed (never reported, say): they make the result untrustworthy.
    ``reasons`` are extra short strings, added to those derived here. A run ``interrupted`` by a
    signal (its name: SIGINT for Ctrl-C, SIGTERM, SIGHUP) is never ok: its last reason is
    ``interrupted by SIGNAL`` and its code that signal's (:data:`INTERRUPT_EXITS`), whatever it
    had reached when it was stopped (the other reasons say what that was).
    """
    silent, departed, missing = _ids(silent), _ids(departed), _ids(missing)
    per_component = converged if agreed_per_component is None else (converged or agreed_per_component)
    why: list[str] = []
    if not per_component:
        why.append("not converged")
    elif not converged:
        why.append(f"partitioned: agreement only within each of {components} components")
    if components > 1 and converged:
        why.append(f"partitioned: {components} components")
    if conflicts:
        why.append(f"conflicts: {conflicts} tasks claimed by more than one agent")
    if not feasible:
        why.append("infeasible: a path breaks a budget, a capacity or a capability")
    if silent:
        why.append("silent: " + ", ".join(silent))
    if missing:
        why.append("missing: " + ", ".join(missing))
    why.extend(r for r in reasons if r not in why)
    if interrupted and f"interrupted by {interrupted}" not in why:
        why.append(f"interrupted by {interrupted}")
    ok = converged and components <= 1 and not conflicts and feasible and not silent and not missing and not why
    degraded = (
        per_component
        and feasible
        and not missing
        and (components > 1 or bool(silent))
        and (conflicts == 0 or components > 1)
    )
    code = EXIT_OK if ok else (EXIT_DEGRADED if degraded else EXIT_FAILED)
    if interrupted:
        code = INTERRUPT_EXITS.get(interrupted, EXIT_INTERRUPTED)
    return {
        "ok": bool(ok),
        "reasons": why,
        "silent": silent,
        "departed": departed,
        "revision": int(revision),
        "exit_code": code,
        "warnings": list(warnings),
    }


def exit_code(result: Mapping[str, Any]) -> int:
    """The exit code of a result document: 130 when interrupted (129 or 143 when its
    ``interrupted_by`` is SIGHUP or SIGTERM), else its verdict's code."""
    if result.get("interrupted"):
        return INTERRUPT_EXITS.get(str(result.get("interrupted_by", "SIGINT")), EXIT_INTERRUPTED)
    verdict = result.get("verdict")
    if not isinstance(verdict, Mapping):
        return EXIT_FAILED
    return int(verdict.get("exit_code", EXIT_FAILED))
