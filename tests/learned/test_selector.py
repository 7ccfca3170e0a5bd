"""The shipped selector: loads, is deterministic, and is identical for a mission sent over JSON."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.validate import loads_scenario
from aicbba_daemon.learned import HEURISTICS, choose, predict, select_heuristic, shipped_weights
from aicbba_daemon.learned.gcn import DEFAULT_WEIGHTS, WeightsError, load_weights, sidecar_path


def test_shipped_weights_load_and_are_small() -> None:
    w = shipped_weights()
    assert DEFAULT_WEIGHTS.stat().st_size < 200_000
    meta = json.loads(sidecar_path(DEFAULT_WEIGHTS).read_text())
    assert meta["feature_version"] == w.meta["feature_version"]
    assert "test_metrics" in meta and "data" in meta


@pytest.mark.parametrize("family", FAMILIES)
def test_deterministic_and_finite(family: str) -> None:
    scn = generate(family, 5, 25, seed=11)
    h1, p1 = select_heuristic(scn)
    h2, p2 = select_heuristic(scn)
    assert h1 == h2 and p1 == p2 and h1 in HEURISTICS
    assert set(p1) == set(HEURISTICS) and all(np.isfinite(v) for v in p1.values())
    assert p1[h1] == max(p1.values())


@pytest.mark.parametrize("seed", range(4))
def test_same_choice_after_json_roundtrip(seed: int) -> None:
    scn = generate(FAMILIES[seed % len(FAMILIES)], 3 + seed, 10 + 7 * seed, seed=seed)
    other = loads_scenario(json.dumps(scn.to_json()))
    assert select_heuristic(scn) == select_heuristic(other)


def test_ties_go_to_first_heuristic() -> None:
    assert choose({"H1": 1.0, "H2": 1.0 + 1e-13, "H3": 0.0, "H4": 1.0}, 10.0) == "H1"
    assert choose({"H1": 1.0, "H2": 2.0, "H3": 0.0, "H4": 1.0}) == "H2"


def test_bad_weights_are_rejected(tmp_path) -> None:
    with pytest.raises(WeightsError):
        load_weights(tmp_path / "missing.npz")
    np.savez(tmp_path / "bad.npz", conv0_w=np.zeros((2, 2)))
    with pytest.raises(WeightsError, match="weights"):
        load_weights(tmp_path / "bad.npz")


def test_inference_never_imports_torch() -> None:
    code = (
        "import sys; from aicbba_daemon.core.generate import generate; "
        "from aicbba_daemon.learned import select_heuristic; select_heuristic(generate('uniform', 3, 9, 1)); "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_predictions_scale_with_rewards() -> None:
    scn = generate("uniform", 4, 20, seed=4)
    preds = predict(scn)
    assert abs(sum(preds.values())) < 10 * sum(t.reward for t in scn.tasks)
