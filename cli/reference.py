"""``aicbba experiment reference``: plain CBBA, AI-CBBA and AI-CBBA with the improvement phase as
a fraction of the centralised reference (PyVRP), by family and size. Needs the ``pyvrp`` extra."""

from __future__ import annotations

from pathlib import Path

import typer

from .learned import _experiment, _out_dir, _positive, fail, progress_bar


def _sizes(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.split(","):
        n, sep, m = part.strip().partition("x")
        if not (sep and n.isdigit() and m.isdigit() and int(n) >= 1 and int(m) >= 1):
            fail("sizes", f"expected AGENTSxTASKS[,AGENTSxTASKS...] such as 10x50,10x100 (got '{text}')")
        out.append((int(n), int(m)))
    return out


def reference_command(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    sizes: str = typer.Option("10x50,10x100", "--sizes", help="Scenario sizes, AGENTSxTASKS, comma-separated."),
    seeds: int = typer.Option(5, "--seeds", help="Scenarios per family and size."),
    seed: int = typer.Option(70_000, "--seed", help="First held-out scenario seed."),
    time_limit: float = typer.Option(2.0, "--time-limit", help="PyVRP's search time per scenario, in seconds."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """Plain CBBA, AI-CBBA and AI-CBBA + improvement phase as a fraction of PyVRP's score."""
    from aicbba_daemon.algorithms.pyvrp_ref import MissingExtraError, import_pyvrp
    from aicbba_daemon.core.catalog import FAMILIES
    from aicbba_daemon.experiments import reference as ex

    grid = _sizes(sizes)
    _positive(seeds, "seeds")
    _positive(seed, "seed", 0)
    if not (0 < time_limit < float("inf")):
        fail("time-limit", f"must be a positive number of seconds (got {time_limit})")
    try:
        import_pyvrp()
    except MissingExtraError as exc:
        fail("-", str(exc).split(": ", 1)[1])
    _out_dir(out)
    with progress_bar("reference", len(grid) * len(FAMILIES) * seeds, as_json) as advance:
        data = ex.reference_data(grid, seeds, seed, time_limit, progress=advance)
    _experiment("reference", out, as_json, data, ex.plot_reference)


def live_command(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    size: str = typer.Option("10x50", "--size", help="Scenario size, AGENTSxTASKS."),
    streams: int = typer.Option(10, "--streams", help="Event streams (one seeded scenario each)."),
    events: int = typer.Option(20, "--events", help="Task events per stream."),
    seed: int = typer.Option(0, "--seed", help="First scenario seed."),
    family: str = typer.Option("uniform", "--family", help="Scenario family."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """Replan policies (keep, last:N, full) on streams of task events, in process: churn and score."""
    from aicbba_daemon.core.catalog import FAMILIES
    from aicbba_daemon.experiments import live as ex

    ((n, m),) = _sizes(size) if "," not in size else fail("size", "one size only, such as 10x50")
    _positive(streams, "streams")
    _positive(events, "events")
    _positive(seed, "seed", 0)
    if family not in FAMILIES:
        fail("family", f"must be one of {', '.join(FAMILIES)} (got '{family}')")
    _out_dir(out)
    with progress_bar("live", streams * len(ex.POLICIES), as_json) as advance:
        data = ex.live_data(n, m, streams, events, seed, family, progress=advance)
    _experiment("live", out, as_json, data, ex.plot_live)
