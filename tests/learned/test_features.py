"""The mission graph: shapes, scale-freeness, edge rules and the normalised adjacency."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import scenario_from_dict
from aicbba_daemon.learned.features import (FEATURE_VERSION, N_GRAPH, N_NODE, NODE_FEATURES, mission_graph,
                                            normalise_adjacency)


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
    doc = {"version": 1, "agents": [{"id": "a", "start": [0, 0], "energy": 10.0}],
           "tasks": [{"id": "near", "position": [5, 0], "reward": 1.0},
                     {"id": "far", "position": [50, 0], "reward": 1.0}]}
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
    doc = generate("clustered", 5, 20, seed=2).to_json()
    rev = dict(doc, agents=doc["agents"][::-1], tasks=doc["tasks"][::-1])
    a, b = mission_graph(scenario_from_dict(doc)), mission_graph(scenario_from_dict(rev))
    np.testing.assert_allclose(a.g, b.g, atol=1e-12)
    np.testing.assert_allclose(np.sort(a.x, axis=0), np.sort(b.x, axis=0), atol=1e-12)
