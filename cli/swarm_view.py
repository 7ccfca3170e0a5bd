"""Rich views of swarm runs: live progress on stderr, the metrics table, the Table II table."""

from __future__ import annotations

import time
from typing import Any

from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text


class ProgressView:
    """Live progress of a swarm run on stderr (quiet when disabled or stderr is not a terminal)."""

    def __init__(self, scn: Any, *, enabled: bool = True) -> None:
        self.scn = scn
        self.console = Console(stderr=True)
        self.enabled = enabled and self.console.is_terminal
        self.live: Live | None = None
        self._last = 0.0

    def __enter__(self) -> ProgressView:
        if self.enabled:
            self.live = Live(
                Text("starting the swarm ..."), console=self.console, refresh_per_second=10, transient=True
            )
            self.live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.live is not None:
            self.live.__exit__(*exc)

    def update(self, run: Any) -> None:
        """Called by the orchestrator's watch loop; redraws at most 20 times a second."""
        now = time.monotonic()
        if self.live is None or now - self._last < 0.05 or run.snapshot is None:
            return
        self._last = now
        s = run.snapshot
        events = ", ".join(f"{w} {a}" for _, w, a in run.events) or "none"
        self.live.update(
            Text(
                f"{self.scn.name}: {now - run.t_publish:6.2f} s  live {len(s.live)}/{self.scn.n_agents}  "
                f"reported {s.reported}  settled {s.settled}  distinct digests {s.digests}  events: {events}"
            )
        )


def _seconds(value: Any) -> str:
    return f"{value:.3f} s" if isinstance(value, (int, float)) else "-"


def metrics_footer(m: dict[str, Any], width: int | None = None) -> str:
    """The headline figures under the metrics table, broken only between phrases."""
    from .common import phrase_lines

    conv, detect = m.get("time_to_converge_s"), m.get("time_to_detect_s")
    converged = (
        f"converged after {_seconds(conv)}" + (f" (detected after {_seconds(detect)})" if detect is not None else "")
        if conv is not None
        else "not converged"
    )
    parts = [
        f"startup {_seconds(m.get('startup_s'))}",
        converged,
        f"agreement {m['agreement']:.2f}",
        f"dropped {m['messages_dropped']}",
        f"invalid {m['invalid_messages']}",
    ]
    return phrase_lines(parts, width)


def metrics_table(result: dict[str, Any], width: int | None = None) -> Group:
    """The convergence metrics and per-agent figures of a swarm result, its footer under it."""
    m = result["metrics"]
    t = Table(title="swarm metrics", show_header=True)
    for col in ("agent", "alive", "settled", "rounds", "bids", "bytes", "dropped", "digest"):
        t.add_column(col, justify="left" if col in ("agent", "digest") else "right")
    for aid, r in m["per_agent"].items():
        t.add_row(
            aid,
            "yes" if r["alive"] else "no",
            "yes" if r.get("settled") else "no",
            str(r.get("rounds", "-")),
            str(r.get("bids_sent", "-")),
            str(r.get("bytes_sent", "-")),
            str(r.get("dropped", "-")),
            (r.get("digest") or "-")[:8],
        )
    return Group(t, Text(metrics_footer(m, width)))


def table2_table(rows: list[dict[str, Any]]) -> Table:
    """Ours beside the paper's Table II (allocation time in seconds by number of agents); fits 80
    columns (two-line headers, no vertical rules)."""
    t = Table(
        title="Table II: allocation time (s), ours vs paper",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        pad_edge=False,
        collapse_padding=True,
    )
    t.add_column("agents", justify="right", no_wrap=True)
    for who in ("ours", "paper"):
        for k in ("min", "avg", "max", "std"):
            t.add_column(f"{who}\n{k}", justify="right", no_wrap=True)
    t.add_column("converged", justify="right", no_wrap=True)
    for r in rows:
        p = r["paper"]
        t.add_row(
            str(r["agents"]),
            *(f"{r[k]:.3f}" for k in ("min", "avg", "max", "std")),
            *(f"{p[k]:.3f}" for k in ("min", "avg", "max", "std")),
            f"{r['converged']}/{r['runs']}",
        )
    return t


def live_lines(result: dict[str, Any]) -> list[str]:
    """A live run's summary (``swarm run --events`` / ``--drive``): each event, then the outcome."""
    live = result.get("live")
    if not live:
        return []
    lines = []
    for row in live["events"]:
        how = (
            f"agreed in {row['elapsed_s']:.2f} s" if row.get("agreed") else f"NOT agreed ({row.get('why', 'timeout')})"
        )
        bad = f"; violations: {'; '.join(row['violations'])}" if row.get("violations") else ""
        lines.append(f"live event at {row['at_s']:g} s: {row['event']} {row.get('what', '')}: {how}{bad}")
    state = "agreed" if live["agreed"] else "not agreed"
    bad = f", {len(live['violations'])} violations: {'; '.join(live['violations'])}" if live["violations"] else ""
    lines.append(
        f"live: {len(live['events'])} events, {state} on mission {live['mission']} (revision {live['revision']}), "
        f"banked {live['banked']:g}{bad}"
    )
    return lines
