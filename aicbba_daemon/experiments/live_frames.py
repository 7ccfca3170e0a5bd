"""``live_frames.png`` of ``aicbba experiment live``: the map of one live mission after each event.

The experiment's first stream (the same seeded scenario and events as its rows for stream 0) is
run under one replan policy by :class:`~aicbba_daemon.sim.live.LiveSimulation`; a frame is the
allocation before the events and after each event, and a bounded, evenly spaced choice of them
(the first and the last always among them) is drawn as a grid of small maps
(:func:`~.mapplot.frames_figure`): the new task ringed red, the tasks that changed owner
(the churn) ringed orange, cancelled ones as grey plus signs, each
agent in its colour, so a reader sees tasks arrive and paths change.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..core.generate import generate
from ..core.scoring import evaluate
from ..sim.live import LiveSimulation
from ..sim.simulator import SimConfig
from .live import stream
from .mapplot import MapFrame, frames_figure
from .plot import pyplot, save_png

#: The most maps one ``live_frames.png`` holds.
MAX_FRAMES = 24


def chosen(count: int, panels: int) -> list[int]:
    """``panels`` evenly spaced indices of ``range(count)``, the first and the last included."""
    if panels >= count:
        return list(range(count))
    return sorted({int(round(x)) for x in np.linspace(0, count - 1, max(panels, 2))})


def live_frames(
    n: int,
    m: int,
    events: int,
    seed: int = 0,
    family: str = "uniform",
    heuristic: str = "H2",
    policy: str = "keep",
    panels: int = 12,
) -> list[MapFrame]:
    """Frames of stream ``seed``: the converged mission, then after each of ``events`` events; at
    most ``panels`` of them (:func:`chosen`)."""
    scn = generate(family, n, m, seed=seed)
    live = LiveSimulation(scn, heuristic, SimConfig(seed=seed), policy=policy)
    score = evaluate(scn.problem, live.outcome.paths).score
    frames = [MapFrame(scn, live.outcome.paths, f"before the events\nscore {score:.1f} · {_open(live)} open")]
    for k, (add, cancel) in enumerate(stream(seed, scn.task_ids, events)):
        parent = live.scn
        ev = live.apply(add, cancel)
        score = evaluate(ev.scenario.problem, ev.outcome.paths).score
        what = " ".join([f"+{t.id}" for t in add] + [f"\u2212{t}" for t in cancel])
        frames.append(
            MapFrame(
                ev.scenario,
                ev.outcome.paths,
                f"event {k + 1}: {what}\nscore {score:.1f} · churn {len(ev.churn)} · {_open(live)} open",
                added=frozenset(t.id for t in add),
                moved=frozenset(ev.churn),
                cancelled=tuple(parent.tasks[parent.task_index[t]].position for t in cancel),
            )
        )
    return [frames[k] for k in chosen(len(frames), panels)]


def _open(live: LiveSimulation) -> int:
    return live.scn.n_tasks - sum(len(p) for p in live.outcome.paths)


def plot_live_frames(frames: Sequence[MapFrame], out: Path, title: str) -> list[Path]:
    """``live_frames.png`` in ``out`` (nothing without matplotlib or frames)."""
    if not frames or pyplot() is None:
        return []
    return [save_png(frames_figure(frames, title), out / "live_frames.png")]
