"""``--plot FILE.png`` of ``solve`` and ``swarm run``: the map of the result, an extra file.

The map (:mod:`aicbba_daemon.experiments.mapplot`) is drawn from the printed result, so from the
assignment derived from the agreed state, never from an agent's word alone; the result on stdout
and in ``--out`` is the same with or without ``--plot``. The flag is checked before any work:
matplotlib (the ``plot`` extra) missing, a name not ending in ``.png``, a directory, a missing
or read-only folder are one line, exit 2. A map that cannot be written at the end (a full disk)
is one line, exit 4, after the result was printed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from .common import check_out_file, die, err

PlotFile = Annotated[
    Path | None,
    typer.Option(
        "--plot",
        help="Also draw the map (agents, tasks by owner, each agent's path) to this PNG file; needs the plot extra.",
        show_default=False,
    ),
]
MISSING_EXTRA = 'needs matplotlib, the "plot" extra (pip install ".[plot]" in the aicbba checkout)'


def check_plot_file(path: Path | None, option: str = "--plot") -> None:
    """Exit 2 in one line when ``path`` cannot take the map, or matplotlib is missing."""
    if path is None:
        return
    check_out_file(path, option)
    if path.suffix.lower() != ".png":
        die(f"{option}: must end in .png (got '{path.name}')")
    from aicbba_daemon.experiments import plot

    if plot.pyplot() is None:
        die(f"{option}: {MISSING_EXTRA}")


def write_map(path: Path | None, scn: Any, result: dict[str, Any], option: str = "--plot") -> str | None:
    """Draw ``result`` on ``scn`` to ``path`` (atomically); the one-line problem when it failed."""
    if path is None:
        return None
    from aicbba_daemon.experiments.mapplot import map_figure
    from aicbba_daemon.experiments.plot import save_png

    try:
        fig = map_figure(scn, result)
    except (KeyError, ValueError) as exc:  # a result not of this scenario: never lose the result for it
        return f"{option}: cannot draw the map of this result ({exc}); nothing written"
    try:
        save_png(fig, path)
    except OSError as exc:
        return f"{option}: cannot write {path} ({exc.strerror or exc})"
    return None


def report_map(path: Path | None, problem: str | None) -> bool:
    """After the result: ``map: FILE`` on stderr, or the problem's ``error:`` line; True when it
    failed (the caller exits 4 once the result is out)."""
    if path is None:
        return False
    line = f"error: {problem}" if problem is not None else f"map: {path}"
    err.print(line, soft_wrap=True, markup=False, highlight=False)
    return problem is not None
