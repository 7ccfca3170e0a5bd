"""The mission graph: shapes, scale-freeness, edge rules and the normalised adjacency."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.learned.features import (
    FEATURE_VERSION,
    N_GRAPH,
    N_NODE,
    NODE_FEATURES,
    mission_graph,
    normalise_adjacency,
)


@pytest.mark.parametrize("family", FAMILIES)
def test_shapes_and_finite(family: str) -> None:
    scn = generate(family, 4, 15, seed=3)
    g = mission_graph(scn)
    assert g.x.shape == (19, N_NODE) and g.a_hat.shape == (19, 19) and g.g.shape == (N_GRAPH,)
    assert np.isfinite(g.x).all() and np.isfinite(g.a_hat).all() and np.isfinite(g.g).all()
    assert g.scale == pytest.approx(sum(t.reward for t in scn.tasks))
    assert (g.x[:15, 0] == 1).all() and (g.x[15:, 0] == 0).all()


def test_feature_names_and_version() -> None:
    assert len(NODE_FEATURES) == N_NODE and isinstance(FEATURE_VERSION, int)


def _scaled(doc: dict, space: float, value: float) -> dict:
    doc = json.loads(json.dumps(doc))
    for a in doc["agents"]:
        a["start"] = [c * space for c in a["start"]]
        if a.get("end") is not None:
            a["end"] = [c * space for c in a["end"]]
        if a.get("energy") is not None:
            a["energy"] *= space * value
        a["energy_per_distance"] = a.get("energy_per_distance", 1.0) * value
    for t in doc["tasks"]:
        t["position"] = [c * space for c in t["position"]]
        t["reward"] *= space * value
    return doc


@pytest.mark.parametrize("family", ["uniform", "hetero", "tight"])
def test_scale_free(family: str) -> None:
    doc = generate(family, 3, 12, seed=5).to_json()
    a = mission_graph(scenario_from_dict(doc))
    b = mission_graph(scenario_from_dict(_scaled(doc, 7.5, 3.0)))
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(a.g, b.g, atol=1e-9)
    np.testing.assert_allclose(a.a_hat, b.a_hat, atol=1e-12)


def test_adjacency_normalisation() -> None:
    a = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], float)
    d = np.array([2.0, 3.0, 2.0])
    expected = (a + np.eye(3)) / np.sqrt(np.outer(d, d))
    np.testing.assert_allclose(normalise_adjacency(a), expected)


def test_agent_edges_follow_reachability() -> None:
    doc = {
        "version": 1,
        "agents": [{"id": "a", "start": [0, 0], "energy": 10.0}],
        "tasks": [{"id": "near", "position": [5, 0], "reward": 1.0}, {"id": "far", "position": [50, 0], "reward": 1.0}],
    }
    g = mission_graph(scenario_from_dict(doc))
    assert g.a_hat[2, 0] > 0 and g.a_hat[2, 1] == 0
    assert g.a_hat[0, 1] > 0  # task-task nearest neighbours


def test_empty_and_tiny_missions() -> None:
    doc = {"version": 1, "agents": [{"id": "a", "start": [0, 0]}], "tasks": []}
    g = mission_graph(scenario_from_dict(doc))
    assert g.x.shape == (1, N_NODE) and np.isfinite(g.x).all() and g.scale == 1.0
    doc["tasks"] = [{"id": "t", "position": [0, 0], "reward": 0.0}]
    g = mission_graph(scenario_from_dict(doc))
    assert np.isfinite(g.x).all() and np.isfinite(g.g).all()


def test_permutation_invariant_graph_features() -> None:
    from aicbba_daemon.learned.features import GRAPH_FEATURES

    doc = generate("clustered", 5, 20, seed=2).to_json()
    rev_tasks = dict(doc, tasks=doc["tasks"][::-1])
    rev_all = dict(rev_tasks, agents=doc["agents"][::-1])
    a = mission_graph(scenario_from_dict(doc))
    b, c = mission_graph(scenario_from_dict(rev_tasks)), mission_graph(scenario_from_dict(rev_all))
    np.testing.assert_allclose(a.g, b.g, atol=1e-12)
    np.testing.assert_allclose(np.sort(a.x, axis=0), np.sort(c.x, axis=0), atol=1e-12)
    # Reordering agents changes only the rollouts: under H2 every agent bids the bare reward, so
    # SGA (like CBBA) gives each task to the lowest-index agent that can do it.
    rollout = np.array([name.startswith("sga_") for name in GRAPH_FEATURES])
    np.testing.assert_allclose(a.g[~rollout], c.g[~rollout], atol=1e-12)
    keep = [GRAPH_FEATURES.index(f"sga_{h}") for h in ("H1", "H3")]
    np.testing.assert_allclose(a.g[keep], c.g[keep], atol=1e-12)


@pytest.mark.parametrize("family", ["uniform", "depot", "hetero"])
def test_rollout_features_are_the_sga_scores(family: str) -> None:
    from aicbba_daemon.learned.features import GRAPH_FEATURES, HEURISTICS
    from aicbba_daemon.solve import solve

    scn = generate(family, 4, 18, seed=11)
    g = mission_graph(scn)
    sga = np.array([solve(scn, "greedy", h).score for h in HEURISTICS]) / g.scale
    named = dict(zip(GRAPH_FEATURES, g.g))
    np.testing.assert_allclose([named[f"sga_{h}"] for h in HEURISTICS], sga, atol=1e-9)
    np.testing.assert_allclose([named[f"sga_gap_{h}"] for h in HEURISTICS], sga - sga.max(), atol=1e-9)
    assert max(named[f"sga_gap_{h}"] for h in HEURISTICS) == 0.0
    assert [named[f"sga_best_{h}"] for h in HEURISTICS] == [float(v >= sga.max() - 1e-9) for v in sga]


def test_rollout_reuses_h1_for_h4_only_when_every_budget_is_unlimited() -> None:
    from aicbba_daemon.learned.features import rollout_scores
    from aicbba_daemon.solve import solve

    doc = generate("uniform", 4, 20, seed=4).to_json()
    for a in doc["agents"]:
        a["energy"] = None
    unlimited = scenario_from_dict(doc)
    r = rollout_scores(unlimited)
    assert r[3] == r[0] == pytest.approx(solve(unlimited, "greedy", "H4").score)
    doc["agents"][0]["energy"] = 80.0  # one finite budget: H4 differs from H1 for that agent
    mixed = scenario_from_dict(doc)
    assert rollout_scores(mixed)[3] == pytest.approx(solve(mixed, "greedy", "H4").score)
