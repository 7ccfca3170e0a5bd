"""Numpy inference equals the torch model it was exported from (to 1e-5) on random graphs."""

from __future__ import annotations

import numpy as np
import pytest

from aicbba_daemon.learned.features import N_GRAPH, N_NODE, MissionGraph, normalise_adjacency
from aicbba_daemon.learned.gcn import GCNWeights, forward, load_weights, save_weights, shapes

torch = pytest.importorskip("torch")
from aicbba_daemon.learned.train import TorchGCN, export_arrays, pad_batch  # noqa: E402


def _random_graph(rng: np.random.Generator) -> MissionGraph:
    n = int(rng.integers(2, 40))
    a = (rng.random((n, n)) < 0.2).astype(float)
    a = np.triu(a, 1)
    a = a + a.T
    return MissionGraph(
        x=rng.normal(size=(n, N_NODE)),
        a_hat=normalise_adjacency(a),
        g=rng.normal(size=N_GRAPH),
        scale=1.0,
        n_tasks=n - 1,
        n_agents=1,
    )


def _model(seed: int) -> TorchGCN:
    torch.manual_seed(seed)
    model = TorchGCN()
    with torch.no_grad():
        model.x_mean.normal_()
        model.x_std.uniform_(0.5, 2.0)
        model.g_mean.normal_()
        model.g_std.uniform_(0.5, 2.0)
        model.y_mean.fill_(0.3)
        model.y_std.fill_(1.7)
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))  # make sure ReLUs are neither all on nor all off
    return model.eval()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numpy_forward_equals_torch(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = _model(seed)
    w = GCNWeights(export_arrays(model))
    graphs = [_random_graph(rng) for _ in range(12)]
    with torch.no_grad():
        out = model(*pad_batch(graphs)).numpy()
    for k, gr in enumerate(graphs):
        np.testing.assert_allclose(forward(w, gr.x, gr.a_hat, gr.g), out[k], atol=1e-5, rtol=1e-5)


def test_padding_does_not_leak() -> None:
    rng = np.random.default_rng(7)
    model = _model(7)
    graphs = [_random_graph(rng) for _ in range(5)]
    with torch.no_grad():
        batched = model(*pad_batch(graphs)).numpy()
        single = np.concatenate([model(*pad_batch([g])).numpy() for g in graphs])
    np.testing.assert_allclose(batched, single, atol=1e-5)


def test_save_load_roundtrip(tmp_path) -> None:
    arrays = export_arrays(_model(3))
    path = save_weights(tmp_path / "m.npz", arrays, {"note": "x"})
    w = load_weights(path)
    assert w.meta["note"] == "x" and set(shapes()) <= set(w.arrays)
    for k, v in arrays.items():
        np.testing.assert_allclose(w[k], v, rtol=1e-6, atol=1e-7)


def test_output_is_a_residual_on_the_sga_rollouts() -> None:
    """With the output layer zeroed the prediction is exactly each heuristic's SGA score."""
    from aicbba_daemon.core.generate import generate
    from aicbba_daemon.learned.features import HEURISTICS, mission_graph
    from aicbba_daemon.learned.gcn import predict_graph
    from aicbba_daemon.solve import solve

    arrays = export_arrays(_model(4))
    arrays["out_w"][:] = 0.0
    arrays["out_b"][:] = 0.0
    w = GCNWeights(arrays)
    scn = generate("tight", 3, 14, seed=8)
    sga = [solve(scn, "greedy", h).score for h in HEURISTICS]
    np.testing.assert_allclose(predict_graph(w, mission_graph(scn)), sga, rtol=1e-6, atol=1e-6)
