"""``aicbba experiment reference``: plain CBBA, AI-CBBA and AI-CBBA with the improvement phase as
a fraction of the centralised reference (PyVRP), by family and size. Needs the ``pyvrp`` extra."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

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
    frames: int = typer.Option(
        12,
        "--frames",
        help="Maps in live_frames.png: the first stream before its events and after evenly spaced ones "
        "(first and last included; 0: no live_frames.png).",
    ),
    frames_policy: str = typer.Option("keep", "--frames-policy", help="Replan policy of live_frames.png."),
    drive: float | None = typer.Option(
        None, "--drive", help="Robots drive their plans at SPEED units/s while tasks arrive: live_drive.* instead."
    ),
    rate: float = typer.Option(0.5, "--rate", help="With --drive: task events per second of simulated time."),
    heuristics: str = typer.Option("H1,auto", "--heuristics", help="With --drive: H1..H4 and auto (AI-CBBA), commas."),
    policies: str | None = typer.Option(
        None,
        "--policies",
        help="With --drive: replan policies, commas (default: keep,last:1,last:2,full; with --swarm keep,full).",
    ),
    swarm: bool = typer.Option(
        False,
        "--swarm",
        help="With --drive: run each stream on a fresh swarm of spawned agent daemons over Zenoh on "
        "loopback, in real time (slow: a stream takes its events' time plus the driving).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """Replan policies (keep, last:N, full) on streams of task events, in process: churn and score.

    With matplotlib: live.png (churn and score per policy) and live_frames.png (the map of the
    first stream after its events)."""
    from aicbba_daemon.core.catalog import FAMILIES
    from aicbba_daemon.experiments import live as ex
    from aicbba_daemon.experiments import live_frames as lf
    from aicbba_daemon.transport.missions import check_replan

    ((n, m),) = _sizes(size) if "," not in size else fail("size", "one size only, such as 10x50")
    _positive(streams, "streams")
    _positive(events, "events")
    _positive(seed, "seed", 0)
    if family not in FAMILIES:
        fail("family", f"must be one of {', '.join(FAMILIES)} (got '{family}')")
    if not 0 <= frames <= lf.MAX_FRAMES:
        fail("frames", f"must be in 0..{lf.MAX_FRAMES} (got {frames})")
    try:
        check_replan(frames_policy)
    except ValueError as exc:
        fail("frames-policy", str(exc).partition(": ")[2])
    hs = [h.strip() for h in heuristics.split(",") if h.strip()]
    if not hs or any(h not in ("H1", "H2", "H3", "H4", "auto") for h in hs):
        fail("heuristics", f"must be H1..H4 or auto, separated by commas (got '{heuristics}')")
    if drive is None and (swarm or policies is not None):
        fail("swarm" if swarm else "policies", "only with --drive")
    if drive is not None:
        _positive_float(drive, "drive")
        _positive_float(rate, "rate")
        pols = [p.strip() for p in (policies or ("keep,full" if swarm else ",".join(ex.POLICIES))).split(",")]
        for pol in pols:
            try:
                check_replan(pol)
            except ValueError as exc:
                fail("policies", str(exc).partition(": ")[2])
        from aicbba_daemon.experiments import live_drive as dr

        _out_dir(out)
        kw: dict[str, Any] = dict(speed=drive, rate=rate, seed=seed, family=family, heuristics=hs, policies=pols)
        if swarm:
            from aicbba_daemon.experiments import live_swarm as sw

            with progress_bar("live --drive --swarm", streams * len(hs) * len(pols), as_json) as advance:
                driven = sw.live_swarm_data(n, m, streams, events, progress=advance, **kw)
            swarm_plot = functools.partial(dr.plot_live_drive, name="live_swarm", where="real swarms")
            _experiment("live_swarm", out, as_json, driven, swarm_plot)
            return
        with progress_bar("live --drive", streams * len(hs), as_json) as advance:
            driven = dr.live_drive_data(n, m, streams, events, progress=advance, **kw)
        _experiment("live_drive", out, as_json, driven, dr.plot_live_drive)
        return
    _out_dir(out)
    with progress_bar("live", streams * len(ex.POLICIES), as_json) as advance:
        data = ex.live_data(n, m, streams, events, seed, family, progress=advance)

    def plot(data: dict[str, Any], out: Path) -> list[Path]:
        pngs = ex.plot_live(data, out)
        if not (pngs and frames):
            return pngs
        maps = lf.live_frames(n, m, events, seed, family, policy=frames_policy, panels=frames)
        title = f"live mission: {family} {n}x{m}, stream 0 ({events} events), replan {frames_policy}"
        return pngs + lf.plot_live_frames(maps, out, title)

    _experiment("live", out, as_json, data, plot)


def _positive_float(value: float, field: str) -> None:
    import math

    if not (math.isfinite(value) and value > 0):
        fail(field, f"must be a number > 0 (got {value:g})")
