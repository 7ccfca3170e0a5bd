"""The mission's fault extensions as one agent applies them: the fault schedule and clock skews.

``fault.schedule`` is a list of events sorted by ``at_s`` (seconds after this agent received
the mission, on its own monotonic clock), each one of::

    {"at_s": t, "partition": [[i, ...], [j, ...]]}   # agent indices; the unlisted form one more group
    {"at_s": t, "heal": true}                        # no partition from then on
    {"at_s": t, "drop": p, "latency_ms": x, "jitter_ms": j, "duplicate": q}   # any subset

``fault.clock_skew_ms`` is one integer per agent: agent i stamps with ``time.time() + skew_i/1000``.
Everything is checked here (a bad value refuses the whole mission with ``ValueError``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

MAX_EVENTS = 1000
MAX_AT_S = 86_400.0
MAX_SKEW_MS = 86_400_000
MAX_DELAY_MS = 60_000.0
NET_KEYS = ("drop", "latency_ms", "jitter_ms", "duplicate")


def _number(value: Any, name: str, lo: float, hi: float, *, open_hi: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a number (got {value!r})")
    if not (lo <= value < hi if open_hi else lo <= value <= hi):
        raise ValueError(f"{name}: {value!r} out of range {lo:g}..{hi:g}")
    return float(value)


def check_delays(fault: dict[str, Any], where: str) -> None:
    """Latency and jitter at most :data:`MAX_DELAY_MS` (a delivery heap must drain)."""
    for key in ("latency_ms", "jitter_ms"):
        if key in fault:
            _number(fault[key], f"{where}.{key}", 0.0, MAX_DELAY_MS)


def _groups(spec: Any, n: int, name: str) -> list[frozenset[int]]:
    if not isinstance(spec, list) or not spec or len(spec) > n:
        raise ValueError(f"{name}: must be a non-empty list of at most {n} groups")
    seen: set[int] = set()
    groups = []
    for g in spec:
        if not isinstance(g, list) or not all(type(i) is int and 0 <= i < n for i in g):
            raise ValueError(f"{name}: each group must be a list of agent indices 0..{n - 1}")
        if seen & set(g) or len(set(g)) != len(g):
            raise ValueError(f"{name}: an agent is in two groups")
        seen |= set(g)
        groups.append(frozenset(g))
    rest = frozenset(range(n)) - seen
    return groups + ([rest] if rest else [])


@dataclass(frozen=True)
class Event:
    """One scheduled change: ``partition`` (the groups), ``heal``, or ``net`` (fault settings)."""

    at_s: float
    kind: str
    groups: tuple[frozenset[int], ...] = ()
    net: tuple[tuple[str, float], ...] = ()


def parse_schedule(spec: Any, n: int) -> list[Event]:
    """The checked ``fault.schedule`` of a mission of ``n`` agents (sorted by ``at_s``)."""
    if spec is None:
        return []
    if not isinstance(spec, list) or len(spec) > MAX_EVENTS:
        raise ValueError(f"fault.schedule: must be a list of at most {MAX_EVENTS} events")
    out: list[Event] = []
    for k, ev in enumerate(spec):
        name = f"fault.schedule[{k}]"
        if not isinstance(ev, dict) or "at_s" not in ev:
            raise ValueError(f"{name}: must be a map with at_s")
        at = _number(ev["at_s"], f"{name}.at_s", 0.0, MAX_AT_S)
        if out and at < out[-1].at_s:
            raise ValueError(f"{name}.at_s: events must be sorted by at_s")
        rest = set(ev) - {"at_s"}
        if rest == {"partition"}:
            out.append(Event(at, "partition", tuple(_groups(ev["partition"], n, f"{name}.partition"))))
        elif rest == {"heal"}:
            if ev["heal"] is not True:
                raise ValueError(f"{name}.heal: must be true")
            out.append(Event(at, "heal"))
        elif rest and rest <= set(NET_KEYS):
            net = []
            for key in NET_KEYS:
                if key in ev:
                    prob = key in ("drop", "duplicate")
                    hi = 1.0 if prob else MAX_DELAY_MS
                    net.append((key, _number(ev[key], f"{name}.{key}", 0.0, hi, open_hi=prob)))
            out.append(Event(at, "net", net=tuple(net)))
        else:
            raise ValueError(f"{name}: needs exactly one of partition, heal, or some of {', '.join(NET_KEYS)}")
    return out


def parse_skews(spec: Any, n: int) -> list[int]:
    """The checked ``fault.clock_skew_ms``: ``n`` integers within +-:data:`MAX_SKEW_MS` (zeros if absent)."""
    if spec is None:
        return [0] * n
    if not isinstance(spec, list) or len(spec) != n:
        raise ValueError(f"fault.clock_skew_ms: must hold one integer per agent ({n})")
    for v in spec:
        if type(v) is not int or abs(v) > MAX_SKEW_MS:
            raise ValueError(f"fault.clock_skew_ms: each must be an integer within +-{MAX_SKEW_MS}")
    return list(spec)


class FaultSchedule:
    """The events of one mission, handed out as they fall due (times from mission receipt)."""

    def __init__(self, events: Sequence[Event]) -> None:
        self.events = list(events)
        self.next = 0

    def due(self, elapsed_s: float) -> list[Event]:
        """The events whose time has come since the last call, in order."""
        start = self.next
        while self.next < len(self.events) and self.events[self.next].at_s <= elapsed_s:
            self.next += 1
        return self.events[start : self.next]

    @property
    def next_at(self) -> float:
        """When the next event falls due (seconds from receipt; inf when none is left)."""
        return self.events[self.next].at_s if self.next < len(self.events) else math.inf
