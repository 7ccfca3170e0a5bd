"""A tiny training run: finishes, the loss decreases, saved weights reload in numpy and match torch."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from aicbba_daemon.core.generate import generate  # noqa: E402
from aicbba_daemon.learned import predict  # noqa: E402
from aicbba_daemon.learned.dataset import Record, read_dataset, write_dataset  # noqa: E402
from aicbba_daemon.learned.features import mission_graph  # noqa: E402
from aicbba_daemon.learned.gcn import load_weights  # noqa: E402
from aicbba_daemon.learned.train import TrainConfig, pad_batch, train_and_save  # noqa: E402


def _fake_records(n: int) -> list[Record]:
    """Cheap records whose 'scores' are a smooth function of the mission (no CBBA run needed)."""
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        scn = generate(["uniform", "tight", "loose"][k % 3], int(rng.integers(2, 5)), int(rng.integers(5, 15)), k)
        total = sum(t.reward for t in scn.tasks)
        base = total * (0.3 + 0.05 * scn.n_agents)
        out.append(Record(scenario=scn, scores=(base, 0.8 * base, 0.9 * base, base - 1.0), spec={"k": k}))
    return out


def test_tiny_training_run(tmp_path) -> None:
    recs = _fake_records(60)
    cfg = TrainConfig(seed=0, epochs=25, patience=25, batch_size=16, lr=1e-2)
    res = train_and_save(recs, str(tmp_path / "gcn.npz"), cfg, {"note": "smoke"})
    hist = np.array(res["history"])
    assert hist[-1, 0] < hist[0, 0]
    w = load_weights(tmp_path / "gcn.npz")
    assert w.meta["data"] == {"note": "smoke"} and "pearson" in w.meta["test_metrics"]
    model = res["model"]
    graphs = [mission_graph(r.scenario) for r in recs[:5]]
    with torch.no_grad():
        out = model(*pad_batch(graphs)).numpy()
    y_mean, y_std = w["y_mean"], w["y_std"]
    for k, r in enumerate(recs[:5]):
        expected = (out[k] * y_std + y_mean) * graphs[k].scale
        got = np.array(list(predict(r.scenario, w).values()))
        np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4 * graphs[k].scale)


def test_dataset_file_roundtrip(tmp_path) -> None:
    recs = _fake_records(3)
    rows = [{"scenario": r.scenario.to_json(), "spec": r.spec, "scores": list(r.scores)} for r in recs]
    assert write_dataset(tmp_path / "d.jsonl.gz", rows, {"seed": 0}) == 3
    header, back = read_dataset(tmp_path / "d.jsonl.gz")
    assert header["seed"] == 0 and [b.scores for b in back] == [r.scores for r in recs]


def test_generation_is_seeded_and_worker_independent() -> None:
    from aicbba_daemon.learned.dataset import generate_records
    from aicbba_daemon.solve import solve

    one = list(generate_records(4, 5, workers=1, solver=solve))
    two = list(generate_records(4, 5, workers=2, solver=solve))
    assert [r["scores"] for r in one] == [r["scores"] for r in two]
    assert all(len(r["scores"]) == 4 and np.isfinite(r["scores"]).all() for r in one)
