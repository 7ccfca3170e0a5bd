"""The learned heuristic selector of AI-CBBA: a GCN predicts each heuristic's real score.

``select_heuristic(scn)`` is what every agent runs on the announced mission: it builds the
mission graph, runs the numpy GCN on the shipped weights and picks the heuristic with the
highest predicted score. It is a pure function of the mission, so every agent picks the same.
Torch is never imported here (only ``train`` imports it, for training).
"""

from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path

from ..core.model import Scenario
from .features import FEATURE_VERSION, mission_graph
from .gcn import HEURISTICS, GCNWeights, WeightsError, load_weights, predict_graph

__all__ = ["FEATURE_VERSION", "HEURISTICS", "WeightsError", "predict", "select_heuristic", "shipped_weights", "choose"]

#: Predictions closer than this (relative to the mission scale) count as a tie, broken by order.
TIE_RTOL = 1e-9
#: Environment variable naming a weights file to use instead of the shipped one (``swarm run
#: --weights`` sets it for the agents it spawns).
WEIGHTS_ENV = "AICBBA_WEIGHTS"


@lru_cache(maxsize=4)
def _cached(path: str | None) -> GCNWeights:
    return load_weights(path)


def shipped_weights(path: str | Path | None = None) -> GCNWeights:
    """The weights (``$AICBBA_WEIGHTS`` if set, else the shipped ones, by default), loaded once and cached."""
    if path is None:
        path = os.environ.get(WEIGHTS_ENV) or None
    return _cached(None if path is None else str(path))


def predict(scn: Scenario, weights: GCNWeights | None = None) -> dict[str, float]:
    """Predicted real score of CBBA with each heuristic on ``scn``: ``{"H1": ..., "H4": ...}``."""
    w = weights if weights is not None else shipped_weights()
    graph = mission_graph(scn)
    scores = predict_graph(w, graph)
    return {h: float(s) for h, s in zip(HEURISTICS, scores)}


def choose(predictions: dict[str, float], scale: float = 1.0) -> str:
    """The heuristic with the highest prediction; near-ties go to the first in ``HEURISTICS``
    order, so that last-bit floating-point differences between hosts cannot split the team."""
    bad = [h for h in HEURISTICS if not math.isfinite(predictions[h])]
    if bad:
        raise ValueError(
            f"selector: the predicted score of {', '.join(bad)} is not a finite number (mission scale {scale:g})"
        )
    best = max(predictions.values())
    tol = TIE_RTOL * max(abs(scale), abs(best), 1.0)
    return next(h for h in HEURISTICS if predictions[h] >= best - tol)


def select_heuristic(scn: Scenario, weights: GCNWeights | None = None) -> tuple[str, dict[str, float]]:
    """AI-CBBA's choice for ``scn``: (chosen heuristic, predicted score per heuristic)."""
    preds = predict(scn, weights)
    return choose(preds, float(scn.problem.reward.sum())), preds
