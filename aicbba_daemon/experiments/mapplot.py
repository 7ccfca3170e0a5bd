"""Maps of an allocation: agents, tasks and each agent's path, drawn with matplotlib (docs/cli.md, ``--plot``).

:func:`map_figure` draws one allocation (``solve --plot``, ``swarm run --plot``), :func:`frames_figure`
a grid of small maps, one per :class:`MapFrame` (``experiment live``: the mission after each
event). Every agent keeps its colour across frames. A path is drawn as its agent travels it:
start, its tasks in path order, then its ``end`` when it has one. Tasks take their owner's
colour; unassigned ones are black crosses; a task that requires a capability has the marker of
that capability (circles are tasks anyone may do; an unassigned one: its cross in that hollow
marker). Scenarios in 3-D are drawn in (x, y).

Figures are returned unsaved (tests read their artists: each path line has the gid
``path/<agent>``, the unassigned tasks ``tasks/open``); :func:`~.plot.save_png` writes them.
Matplotlib is imported only by the callers' :func:`~.plot.pyplot`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..core.model import Scenario
from .plot import pyplot

#: Markers of tasks that require a capability, by the capability's rank in sorted order.
CAPABILITY_MARKERS = ("D", "^", "v", "s", "p", "h", "<", ">")
#: Task ids are written beside the tasks up to this many tasks (one map) or frames' tasks (never).
LABEL_TASKS_UP_TO = 40
#: Agents are named in the legend up to this many (above, by their start labels only).
LEGEND_AGENTS_UP_TO = 12


@dataclass(frozen=True)
class MapFrame:
    """One map: a scenario, each agent's path (task indices in order, in agent order) and a title;
    ``added``: ids of tasks new in this frame (ringed red); ``moved``: ids of tasks whose owner
    changed since the previous frame (ringed orange); ``cancelled``: positions of tasks retired
    since the previous frame (grey plus signs)."""

    scenario: Scenario
    paths: Sequence[Sequence[int]]
    title: str
    added: frozenset[str] = frozenset()
    moved: frozenset[str] = frozenset()
    cancelled: tuple[tuple[float, ...], ...] = field(default_factory=tuple)


def agent_colours(n: int) -> list[Any]:
    """``n`` distinct colours: tab10, then tab20, then evenly spaced hues."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    return [colormaps["hsv"](i / n) for i in range(n)]


def path_points(scn: Scenario, i: int, path: Sequence[int]) -> list[tuple[float, float]]:
    """The (x, y) points agent ``i`` travels: its start, the path's tasks in order, its end if set."""
    agent = scn.agents[i]
    points = [agent.start[:2]] + [scn.tasks[j].position[:2] for j in path]
    if agent.end is not None:
        points.append(agent.end[:2])
    return [(float(x), float(y)) for x, y in points]


def capability_markers(scn: Scenario) -> dict[str | None, str]:
    """The marker of each task kind: ``o`` for tasks anyone may do, one shape per capability."""
    caps = sorted({t.requires for t in scn.tasks if t.requires is not None})
    out: dict[str | None, str] = {None: "o"}
    for k, cap in enumerate(caps):
        out[cap] = CAPABILITY_MARKERS[k % len(CAPABILITY_MARKERS)]
    return out


def draw_map(ax: Any, frame: MapFrame, colours: Sequence[Any], *, small: bool = False) -> None:
    """Draw ``frame`` on the axes ``ax``: paths, agents' starts and ends, tasks by owner and kind."""
    scn = frame.scenario
    size = 0.45 if small else 1.0
    owner = {j: i for i, path in enumerate(frame.paths) for j in path}
    for i, path in enumerate(frame.paths):
        xs, ys = zip(*path_points(scn, i, path))
        (line,) = ax.plot(xs, ys, color=colours[i], lw=1.6 * size + 0.3, alpha=0.85, zorder=2)
        line.set_gid(f"path/{scn.agent_ids[i]}")
    _draw_tasks(ax, frame, owner, colours, size)
    _draw_agents(ax, scn, colours, size, labels=not small or scn.n_agents <= 6)
    if frame.cancelled:
        cx, cy = zip(*(p[:2] for p in frame.cancelled))
        ax.scatter(cx, cy, marker="P", s=60 * size, c="0.6", zorder=3, gid="tasks/cancelled")
    if not small and scn.n_tasks <= LABEL_TASKS_UP_TO:
        for t in scn.tasks:
            ax.annotate(t.id, t.position[:2], xytext=(4, 3), textcoords="offset points", fontsize=7, color="0.25")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(frame.title, fontsize=8 if small else 10)
    if small:  # fewer ticks and no grid: matplotlib's tick layout is most of a grid's drawing time
        ax.tick_params(labelsize=6)
        ax.locator_params(nbins=4)
    else:
        ax.grid(True, lw=0.3, alpha=0.5)


def _draw_tasks(ax: Any, frame: MapFrame, owner: Mapping[int, int], colours: Sequence[Any], size: float) -> None:
    scn = frame.scenario
    markers = capability_markers(scn)
    for kind, marker in markers.items():
        js = [j for j, t in enumerate(scn.tasks) if t.requires == kind and j in owner]
        if js:
            ax.scatter(
                [scn.tasks[j].position[0] for j in js],
                [scn.tasks[j].position[1] for j in js],
                marker=marker,
                s=40 * size,
                c=[colours[owner[j]] for j in js],
                edgecolors="black",
                linewidths=0.5,
                zorder=4,
                gid=f"tasks/{kind or 'any'}",
            )
    open_js = [j for j in range(scn.n_tasks) if j not in owner]
    if open_js:
        ax.scatter(
            [scn.tasks[j].position[0] for j in open_js],
            [scn.tasks[j].position[1] for j in open_js],
            marker="x",
            s=45 * size,
            c="black",
            linewidths=1.6 * size + 0.3,
            zorder=4,
            gid="tasks/open",
        )
    for kind, marker in markers.items():  # an open task that needs a capability: the cross in its hollow shape
        js = [j for j in open_js if kind is not None and scn.tasks[j].requires == kind]
        if js:
            ax.scatter(
                [scn.tasks[j].position[0] for j in js],
                [scn.tasks[j].position[1] for j in js],
                marker=marker,
                s=120 * size,
                facecolors="none",
                edgecolors="0.35",
                linewidths=0.9,
                zorder=3,
                gid=f"tasks/open/{kind}",
            )
    for ids, style, gid in ((frame.added, "solid", "tasks/added"), (frame.moved, (0, (2, 1.5)), "tasks/moved")):
        ring = [t.position[:2] for t in scn.tasks if t.id in ids]
        if ring:
            rx, ry = zip(*ring)
            ax.scatter(
                rx,
                ry,
                s=230 * size,
                facecolors="none",
                edgecolors="black",
                linewidths=1.8 if style == "solid" else 1.1,
                linestyles=style,
                zorder=5,
                gid=gid,
            )


def _draw_agents(ax: Any, scn: Scenario, colours: Sequence[Any], size: float, *, labels: bool) -> None:
    at: dict[tuple[float, ...], list[int]] = {}
    for i, agent in enumerate(scn.agents):
        c = colours[i]
        at.setdefault(tuple(agent.start[:2]), []).append(i)
        ax.scatter(*agent.start[:2], marker="s", s=90 * size, c=[c], edgecolors="black", linewidths=1.0, zorder=6)
        if agent.end is not None:
            ax.scatter(
                *agent.end[:2],
                marker="s",
                s=260 * size,
                facecolors="none",
                edgecolors=[c],
                linewidths=1.6,
                zorder=6,
            )
    if not labels:
        return
    for where, group in at.items():  # agents that start at one place (a depot) share one label
        ax.annotate(
            ", ".join(scn.agent_ids[i] for i in group),
            where,
            xytext=(5, -10),
            textcoords="offset points",
            fontsize=8 if size == 1.0 else 6,
            fontweight="bold",
            color=colours[group[0]] if len(group) == 1 else "black",
            zorder=7,
        )


def _legend(
    fig: Any, scn: Scenario, colours: Sequence[Any], *, frames: bool, idle: frozenset[int] = frozenset()
) -> None:
    from matplotlib.lines import Line2D

    def mark(marker: str, label: str, **kw: Any) -> Any:
        kw.setdefault("markerfacecolor", "0.75")
        kw.setdefault("markeredgecolor", "black")
        return Line2D([], [], ls="none", marker=marker, markersize=kw.pop("size", 7), label=label, **kw)

    handles = [mark("s", "agent's start"), mark("s", "agent's end", markerfacecolor="none", size=12)]
    kinds = capability_markers(scn)
    handles.append(mark("o", "task (any agent), owner's colour"))
    handles += [mark(m, f"task requiring '{cap}'") for cap, m in kinds.items() if cap is not None]
    handles.append(mark("x", "unassigned task", markeredgewidth=2))
    if frames:
        handles.append(mark("o", "new in this event", markerfacecolor="none", markeredgewidth=1.8, size=13))
        handles.append(  # a collection: a legend draws its dashed edge, a line's marker has none
            fig.axes[0].scatter(
                [], [], s=150, facecolors="none", edgecolors="black", linewidths=1.1, linestyles=(0, (2, 1.5))
            )
        )
        handles[-1].set_label("changed owner in this event")
        handles.append(mark("P", "cancelled in this event", markerfacecolor="0.6", markeredgecolor="0.6"))
    if scn.n_agents <= LEGEND_AGENTS_UP_TO:
        handles += [
            Line2D([], [], color=colours[i], lw=2, label=f"{aid}'s path" + (" (idle)" if i in idle else ""))
            for i, aid in enumerate(scn.agent_ids)
        ]
    where = {"loc": "outside right center"} if not frames else {"loc": "outside lower center", "ncol": 4}
    fig.legend(handles=handles, fontsize=8, frameon=False, **where)


def map_title(scn: Scenario, result: Mapping[str, Any]) -> str:
    """``scenario: algorithm (heuristic)`` then score, tasks assigned, agents and the verdict."""
    heuristic = f" ({result['heuristic']})" if result.get("heuristic") else ""
    verdict = result.get("verdict") or {}
    state = "" if verdict.get("ok", True) else f" · verdict: {'; '.join(verdict.get('reasons', [])) or 'not ok'}"
    return (
        f"{result.get('scenario', scn.name)}: {result.get('algorithm', '?')}{heuristic}\n"
        f"score {float(result['score']):.2f} · {result['tasks_assigned']}/{scn.n_tasks} tasks assigned · "
        f"{scn.n_agents} agents{state}"
    )


def map_figure(scn: Scenario, result: Mapping[str, Any]) -> Any:
    """A figure of ``result`` (the contract's result document: its ``assignment``) on ``scn``."""
    plt = pyplot()
    if plt is None:
        raise RuntimeError("matplotlib is not installed (the 'plot' extra)")
    assignment = result["assignment"]
    paths = [[scn.task_index[t] for t in assignment.get(aid, [])] for aid in scn.agent_ids]
    fig, ax = plt.subplots(figsize=(9.5, 7), layout="constrained")
    colours = agent_colours(scn.n_agents)
    draw_map(ax, MapFrame(scn, paths, map_title(scn, result)), colours)
    ax.set_xlabel("x")
    ax.set_ylabel("y" if scn.problem.task_pos.shape[1] < 3 else "y  (3-D scenario: z not shown)")
    _legend(fig, scn, colours, frames=False, idle=frozenset(i for i, p in enumerate(paths) if not p))
    return fig


def frames_figure(frames: Sequence[MapFrame], title: str) -> Any:
    """A grid of small maps, one per frame (every frame of one mission: the same agents)."""
    plt = pyplot()
    if plt is None:
        raise RuntimeError("matplotlib is not installed (the 'plot' extra)")
    if not frames:
        raise ValueError("frames: none to draw")
    cols = min(len(frames), 4)
    rows = math.ceil(len(frames) / cols)
    size = (3.4 * cols, 3.3 * rows + 1.0)
    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False, sharex=True, sharey=True, layout="constrained")
    scn0 = frames[0].scenario
    colours = agent_colours(scn0.n_agents)
    xs = [p[0] for f in frames for p in _all_points(f.scenario)]
    ys = [p[1] for f in frames for p in _all_points(f.scenario)]
    pad = 0.04 * max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    for ax, frame in zip(axes.flat, frames):
        draw_map(ax, frame, colours, small=True)
        ax.set_xlim(min(xs) - pad, max(xs) + pad)
        ax.set_ylim(min(ys) - pad, max(ys) + pad)
        ax.set_aspect("equal", adjustable="box")  # one scale in every frame
    for ax in list(axes.flat)[len(frames) :]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=11)
    _legend(fig, scn0, colours, frames=True)
    fig.get_layout_engine().set(h_pad=0.08)
    return fig


def _all_points(scn: Scenario) -> list[tuple[float, ...]]:
    ends = [a.end for a in scn.agents if a.end is not None]
    return [a.start for a in scn.agents] + ends + [t.position for t in scn.tasks]
