"""The maps of ``--plot`` and ``live_frames.png`` (issue 18, item 8): what is drawn is the result.

The figures are read back through their artists: each agent's path line (gid ``path/<agent>``)
holds start, the assignment's tasks in order and the end; the unassigned tasks are one
collection of their own (``tasks/open``); capability-restricted tasks have their own markers.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.experiments.live import live_data  # noqa: E402
from aicbba_daemon.experiments.live_frames import chosen, live_frames  # noqa: E402
from aicbba_daemon.experiments.mapplot import frames_figure, map_figure  # noqa: E402
from aicbba_daemon.solve import solve  # noqa: E402


def _by_gid(fig, gid):
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def _lines(ax) -> dict[str, np.ndarray]:
    """Each path line of ``ax`` by its gid, as an (n, 2) array of its points."""
    return {ln.get_gid(): np.asarray(ln.get_xydata()) for ln in ax.get_lines() if str(ln.get_gid()).startswith("path/")}


def _expected_path(scn, aid, tasks) -> np.ndarray:
    agent = scn.agents[scn.agent_index[aid]]
    points = [agent.start] + [scn.tasks[scn.task_index[t]].position for t in tasks]
    if agent.end is not None:
        points.append(agent.end)
    return np.array([p[:2] for p in points])


def _with_ends_and_idle():
    """Four agents of which two return to their start (an ``end``), and a result that leaves one
    agent idle and some tasks unassigned: a hand-made result, not an algorithm's."""
    scn = generate("uniform", 4, 9, seed=5)
    agents = tuple(replace(a, end=a.start) if i % 2 else a for i, a in enumerate(scn.agents))
    scn = replace(scn, agents=agents, _index={})
    assignment = {"a0": ["t3", "t0"], "a1": ["t5"], "a2": [], "a3": ["t8", "t1", "t2"]}
    result = {"scenario": scn.name, "algorithm": "cbba", "assignment": assignment, "score": 1.5, "tasks_assigned": 6}
    return scn, result


def test_each_path_line_is_start_tasks_in_order_then_end():
    """The drawn line of every agent is exactly its start, its tasks in the result's order and its
    end when it has one (an idle agent with an end: start -> end; without: its start alone)."""
    scn, result = _with_ends_and_idle()
    fig = map_figure(scn, result)
    lines = _lines(fig.axes[0])
    assert set(lines) == {f"path/{a}" for a in scn.agent_ids}
    for aid, tasks in result["assignment"].items():
        np.testing.assert_allclose(lines[f"path/{aid}"], _expected_path(scn, aid, tasks))
    assert len(lines["path/a1"]) == 3 and len(lines["path/a2"]) == 1  # a1 returns home, a2 (no end) idle


def test_unassigned_tasks_are_drawn_apart_from_the_owned_ones():
    """The tasks in no path, and only those, are the ``tasks/open`` crosses; the owned ones are
    coloured by their owner (the colour of the owner's path line)."""
    scn, result = _with_ends_and_idle()
    fig = map_figure(scn, result)
    (crosses,) = _by_gid(fig, "tasks/open")
    assert sorted(map(tuple, crosses.get_offsets())) == sorted(
        scn.tasks[scn.task_index[t]].position for t in ("t4", "t6", "t7")
    )
    (owned,) = _by_gid(fig, "tasks/any")
    lines = {ln.get_gid(): ln for ln in fig.axes[0].get_lines()}
    owner = {t: a for a, ts in result["assignment"].items() for t in ts}
    from matplotlib.colors import to_rgba

    for (x, y), colour in zip(owned.get_offsets(), owned.get_facecolors()):
        task = next(t.id for t in scn.tasks if t.position == (x, y))
        assert to_rgba(lines[f"path/{owner[task]}"].get_color()) == pytest.approx(tuple(colour))
    assert "6/9 tasks assigned" in fig.axes[0].get_title()


def test_capability_restricted_tasks_have_their_own_markers():
    """hetero scenarios: every capability has a collection of its own, of exactly its owned tasks,
    and one of its unassigned tasks (hollow, around their crosses)."""
    scn = generate("hetero", 5, 20, seed=3)
    result = solve(scn, "cbba", "H1").to_json()
    fig = map_figure(scn, result)
    owned = {t for ts in result["assignment"].values() for t in ts}
    caps = {t.requires for t in scn.tasks if t.requires is not None and t.id in owned}
    assert len(caps) >= 2
    for cap in caps:
        (coll,) = _by_gid(fig, f"tasks/{cap}")
        want = sorted(t.position for t in scn.tasks if t.requires == cap and t.id in owned)
        assert sorted(map(tuple, coll.get_offsets())) == want
    for cap in {t.requires for t in scn.tasks if t.requires is not None and t.id not in owned}:
        (hollow,) = _by_gid(fig, f"tasks/open/{cap}")  # around the unassigned task's cross
        want = sorted(t.position for t in scn.tasks if t.requires == cap and t.id not in owned)
        assert sorted(map(tuple, hollow.get_offsets())) == want
    assert f"score {result['score']:.2f}" in fig.axes[0].get_title()


def test_chosen_frames_are_bounded_and_keep_the_first_and_last():
    assert chosen(5, 12) == [0, 1, 2, 3, 4]
    assert chosen(21, 6) == [0, 4, 8, 12, 16, 20]
    assert chosen(21, 1) == [0, 20]


def test_live_frames_are_the_experiments_first_stream():
    """The frames' scores and churn are the experiment's own rows for stream 0 under the policy,
    each event's new task is ringed and the cancelled ones marked; the grid draws every frame's
    paths as the frame holds them."""
    frames = live_frames(4, 10, 5, seed=3, policy="full", panels=24)
    rows = [r for r in live_data(4, 10, 1, 5, seed=3, policies=("full",))["rows"]]
    assert len(frames) == 6 and frames[0].title.startswith("before the events")
    for k, (frame, row) in enumerate(zip(frames[1:], rows)):
        score, churn = re.search(r"score ([-\d.]+) · churn (\d+)", frame.title).groups()
        assert float(score) == pytest.approx(row["score"], abs=0.05) and int(churn) == row["churn"]
        assert frame.added == {f"e{k}"} and f"e{k}" in frame.scenario.task_ids
        assert len(frame.cancelled) == (1 if k % 4 == 3 else 0)
    fig = frames_figure(frames, "t")
    for ax, frame in zip(fig.axes, frames):
        lines = _lines(ax)
        for i, aid in enumerate(frame.scenario.agent_ids):
            tasks = [frame.scenario.task_ids[j] for j in frame.paths[i]]
            np.testing.assert_allclose(lines[f"path/{aid}"], _expected_path(frame.scenario, aid, tasks))
    assert len(_by_gid(fig, "tasks/added")) == 5 and len(_by_gid(fig, "tasks/cancelled")) == 1
