"""Numpy inference of the heuristic-score GCN (no torch: solving and swarming never import it).

Architecture (the paper's Figure 2, plus the graph-level features documented in ``features``)::

    H1 = relu(A_hat X  W1 + b1)      32 features
    H2 = relu(A_hat H1 W2 + b2)      16 features
    H3 = relu(A_hat H2 W3 + b3)       8 features
    z  = [mean over nodes of H3, g]  8 + N_GRAPH
    z  = relu(z W4 + b4)              8
    z  = relu(z W5 + b5)              8
    y  = z W6 + b6 + s                4 = one normalised score per heuristic

``X`` and ``g`` are standardised with the training set's mean and std; ``s`` is the SGA
rollout score of each heuristic (graph features ``sga_H*``, over the total reward) in the
standardised target space, so the network learns the correction from the greedy rollout to
CBBA's real score (a residual). ``y`` is de-standardised and multiplied by the mission's scale
(its total reward) to give scores.

Weights live in an ``.npz`` (arrays) with a JSON sidecar (feature version, data description,
test metrics); both ship in ``aicbba_daemon/learned/weights``.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .features import FEATURE_VERSION, N_GRAPH, N_NODE, ROLLOUT, MissionGraph

HEURISTICS = ("H1", "H2", "H3", "H4")
CONV_SIZES = (32, 16, 8)
DENSE_SIZES = (8, 8)
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "gcn.npz"
PARAM_NAMES = tuple(
    [f"conv{k}_{p}" for k in range(len(CONV_SIZES)) for p in ("w", "b")]
    + [f"dense{k}_{p}" for k in range(len(DENSE_SIZES)) for p in ("w", "b")]
    + ["out_w", "out_b"]
)
NORM_NAMES = ("x_mean", "x_std", "g_mean", "g_std", "y_mean", "y_std")


class WeightsError(ValueError):
    """A weights file is missing, malformed or made for another feature version."""


@dataclass(frozen=True)
class GCNWeights:
    """The model's arrays (``PARAM_NAMES`` and ``NORM_NAMES``) and the sidecar's metadata."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]


def sidecar_path(npz: Path) -> Path:
    """The JSON sidecar next to a weights file (``gcn.npz`` -> ``gcn.json``)."""
    return npz.with_suffix(".json")


def shapes() -> dict[str, tuple[int, ...]]:
    """The expected shape of every array."""
    out: dict[str, tuple[int, ...]] = {}
    fan_in = N_NODE
    for k, size in enumerate(CONV_SIZES):
        out[f"conv{k}_w"], out[f"conv{k}_b"] = (fan_in, size), (size,)
        fan_in = size
    fan_in += N_GRAPH
    for k, size in enumerate(DENSE_SIZES):
        out[f"dense{k}_w"], out[f"dense{k}_b"] = (fan_in, size), (size,)
        fan_in = size
    out["out_w"], out["out_b"] = (fan_in, len(HEURISTICS)), (len(HEURISTICS),)
    out.update(
        x_mean=(N_NODE,),
        x_std=(N_NODE,),
        g_mean=(N_GRAPH,),
        g_std=(N_GRAPH,),
        y_mean=(len(HEURISTICS),),
        y_std=(len(HEURISTICS),),
    )
    return out


def load_weights(path: str | Path | None = None) -> GCNWeights:
    """Load a weights ``.npz`` and its JSON sidecar, checking shapes and the feature version."""
    npz = Path(path) if path is not None else DEFAULT_WEIGHTS
    if npz.is_dir():
        raise WeightsError(f"weights: {npz} is a directory (expected a weights .npz file)")
    if not npz.is_file():
        raise WeightsError(f"weights: no such file {npz}")
    not_npz = f"weights: {npz} is not a weights file (expected an .npz archive written by aicbba train)"
    try:
        with npz.open("rb") as fh:
            if fh.read(4) != b"PK\x03\x04":  # an .npz is a zip archive
                raise WeightsError(not_npz)
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k], dtype=np.float64) for k in data.files}
    except WeightsError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        detail = "" if "pickle" in str(exc) else f" ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        raise WeightsError(f"{not_npz}{detail}") from None
    for name, shape in shapes().items():
        if name not in arrays:
            raise WeightsError(f"weights.{name}: missing array in {npz}")
        if arrays[name].shape != shape:
            raise WeightsError(f"weights.{name}: shape {arrays[name].shape}, expected {shape}")
    side = sidecar_path(npz)
    try:
        meta = json.loads(side.read_text()) if side.is_file() else {}
    except (OSError, ValueError) as exc:
        raise WeightsError(f"weights: cannot read the sidecar {side} ({exc})") from None
    version = meta.get("feature_version", FEATURE_VERSION)
    if version != FEATURE_VERSION:
        raise WeightsError(f"weights.feature_version: {version}, this code builds version {FEATURE_VERSION}")
    return GCNWeights(arrays=arrays, meta=meta)


def save_weights(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``arrays`` (float32, compressed) to exactly ``path`` and the sidecar ``meta`` (with the
    feature version) beside it, each through a temporary file and a rename."""
    from ..files.atomic import atomic_path, write_text

    npz = Path(path)
    npz.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(npz) as tmp, tmp.open("wb") as fh:  # a file object: numpy appends no ".npz"
        np.savez_compressed(fh, **{k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()})  # type: ignore[arg-type]
    meta = {"feature_version": FEATURE_VERSION, "heuristics": list(HEURISTICS), **meta}
    write_text(sidecar_path(npz), json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return npz


def _relu(z: np.ndarray) -> np.ndarray:
    return np.maximum(z, 0.0)


def forward(w: GCNWeights, x: np.ndarray, a_hat: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The normalised (standardised-space) output for one graph: shape ``(4,)``."""
    h = (x - w["x_mean"]) / w["x_std"]
    for k in range(len(CONV_SIZES)):
        h = _relu(a_hat @ (h @ w[f"conv{k}_w"]) + w[f"conv{k}_b"])
    z = np.concatenate([h.mean(axis=0), (g - w["g_mean"]) / w["g_std"]])
    for k in range(len(DENSE_SIZES)):
        z = _relu(z @ w[f"dense{k}_w"] + w[f"dense{k}_b"])
    return z @ w["out_w"] + w["out_b"] + (g[ROLLOUT] - w["y_mean"]) / w["y_std"]


def predict_graph(w: GCNWeights, graph: MissionGraph) -> np.ndarray:
    """Predicted real scores (one per heuristic, in ``HEURISTICS`` order) for a mission graph."""
    y = forward(w, graph.x, graph.a_hat, graph.g)
    return (y * w["y_std"] + w["y_mean"]) * graph.scale
