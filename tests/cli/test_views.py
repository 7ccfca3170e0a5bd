"""Issue 11, output at 80 columns: the swarm footer says "not converged" rather than "converged after
None s (detected None)", gives its times a unit, breaks only between phrases; Table II's header is
not truncated ("agen..."); the solve summary breaks between phrases too."""

from __future__ import annotations

from typing import Any

from rich.console import Console

from aicbba_cli.common import phrase_lines
from aicbba_cli.swarm_view import metrics_table, table2_table


def render(renderable: Any, width: int = 80) -> str:
    console = Console(width=width, record=True, file=open("/dev/null", "w"))
    console.print(renderable)
    return console.export_text()


def metrics(conv: float | None, detect: float | None) -> dict[str, Any]:
    per_agent = {
        f"a{i}": {
            "alive": True,
            "settled": True,
            "rounds": 5,
            "bids_sent": 100,
            "bytes_sent": 12345,
            "dropped": 1,
            "digest": "abcdef123456",
        }
        for i in range(3)
    }
    return {
        "metrics": {
            "startup_s": 1.234,
            "time_to_converge_s": conv,
            "time_to_detect_s": detect,
            "agreement": 0.5,
            "messages_dropped": 3,
            "invalid_messages": 0,
            "per_agent": per_agent,
        }
    }


def test_the_swarm_footer_without_convergence_says_so() -> None:
    text = render(metrics_table(metrics(None, None)))
    assert "None" not in text and "not converged" in text


def test_the_swarm_footer_gives_every_time_a_unit_and_breaks_between_phrases() -> None:
    text = render(metrics_table(metrics(0.1234, 0.2829), width=70), width=70)
    lines = text.splitlines()
    assert "startup 1.234 s · converged after 0.123 s (detected after 0.283 s)" in lines
    assert "agreement 0.50 · dropped 3 · invalid 0" in lines


def test_table2_keeps_every_header_whole_at_80_columns() -> None:
    rows = [
        {
            "agents": a,
            "min": 0.031,
            "avg": 0.037,
            "max": 0.051,
            "std": 0.004,
            "converged": 10,
            "runs": 10,
            "paper": {"min": 0.5, "avg": 0.54, "max": 0.6, "std": 0.02},
        }
        for a in (2, 10)
    ]
    text = render(table2_table(rows))
    assert "…" not in text and "..." not in text
    assert "agents" in text and "converged" in text and "10/10" in text and "0.051" in text
    assert max(len(line) for line in text.splitlines()) <= 80


def test_phrase_lines_never_breaks_inside_a_phrase() -> None:
    parts = ["score 228.88", "tasks 10/12", "avg distance 47.8", "converged NO", "conflicts 3", "rounds 2"]
    text = phrase_lines(parts, width=30)
    assert all(len(line) <= 30 for line in text.splitlines())
    assert sorted(p for line in text.splitlines() for p in line.split(" · ")) == sorted(parts)
