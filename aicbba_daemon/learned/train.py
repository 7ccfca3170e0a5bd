"""Training of the heuristic-score GCN in torch (the only module of the package importing torch).

The model mirrors ``gcn.forward`` exactly; graphs of different sizes are padded into one batch
with a node mask (padded nodes have zero adjacency rows and columns and are left out of the
mean pooling). The output adds the SGA rollout scores to the network's (a residual, as in
``gcn.forward``), so training learns the correction from greedy rollout to CBBA. Targets are
the real scores divided by the mission's total reward, standardised with one mean and std shared
by the four heuristics, so that their differences, which decide the selection, keep their
meaning; the loss adds a term on those differences.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from .dataset import Record, selection_metrics, split_indices
from .features import N_GRAPH, N_NODE, ROLLOUT, MissionGraph
from .gcn import CONV_SIZES, DENSE_SIZES, HEURISTICS, save_weights


class TorchGCN(nn.Module):
    """The torch twin of ``gcn.forward`` on padded batches."""

    def __init__(self) -> None:
        super().__init__()
        sizes = (N_NODE,) + CONV_SIZES
        self.convs = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        dsizes = (CONV_SIZES[-1] + N_GRAPH,) + DENSE_SIZES
        self.dense = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dsizes[:-1], dsizes[1:]))
        self.out = nn.Linear(DENSE_SIZES[-1], len(HEURISTICS))
        for name in ("x_mean", "x_std", "g_mean", "g_std"):
            size = N_NODE if name.startswith("x") else N_GRAPH
            self.register_buffer(name, torch.zeros(size) if "mean" in name else torch.ones(size))
        self.register_buffer("y_mean", torch.zeros(len(HEURISTICS)))
        self.register_buffer("y_std", torch.ones(len(HEURISTICS)))

    def forward(self, x: torch.Tensor, a: torch.Tensor, mask: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        """x (B, n, F), a (B, n, n), mask (B, n), g (B, G) -> (B, 4) standardised outputs."""
        h = (x - self.x_mean) / self.x_std
        for conv in self.convs:
            h = torch.relu(a @ (h @ conv.weight.T) + conv.bias)
        m = mask.unsqueeze(-1)
        pooled = (h * m).sum(dim=1) / m.sum(dim=1).clamp_min(1.0)
        z = torch.cat([pooled, (g - self.g_mean) / self.g_std], dim=1)
        for layer in self.dense:
            z = torch.relu(layer(z))
        return self.out(z) + (g[:, ROLLOUT] - self.y_mean) / self.y_std


def export_arrays(model: TorchGCN) -> dict[str, np.ndarray]:
    """The model's parameters in the layout of ``gcn.PARAM_NAMES`` and ``gcn.NORM_NAMES``."""
    out: dict[str, np.ndarray] = {}
    for k, conv in enumerate(model.convs):
        out[f"conv{k}_w"], out[f"conv{k}_b"] = conv.weight.detach().T.numpy(), conv.bias.detach().numpy()
    for k, layer in enumerate(model.dense):
        out[f"dense{k}_w"], out[f"dense{k}_b"] = layer.weight.detach().T.numpy(), layer.bias.detach().numpy()
    out["out_w"], out["out_b"] = model.out.weight.detach().T.numpy(), model.out.bias.detach().numpy()
    for name in ("x_mean", "x_std", "g_mean", "g_std", "y_mean", "y_std"):
        out[name] = getattr(model, name).detach().numpy()
    return {k: np.array(v, dtype=np.float64) for k, v in out.items()}


def pad_batch(graphs: Sequence[MissionGraph], dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, ...]:
    """Pad graphs into (x, a_hat, mask, g) tensors."""
    n = max(gr.x.shape[0] for gr in graphs)
    b = len(graphs)
    x, a, mask = np.zeros((b, n, N_NODE)), np.zeros((b, n, n)), np.zeros((b, n))
    for k, gr in enumerate(graphs):
        s = gr.x.shape[0]
        x[k, :s], a[k, :s, :s], mask[k, :s] = gr.x, gr.a_hat, 1.0
    g = np.stack([gr.g for gr in graphs])
    return tuple(torch.as_tensor(t, dtype=dtype) for t in (x, a, mask, g))


@dataclass
class TrainConfig:
    """Hyper-parameters of a training run."""

    seed: int = 0
    epochs: int = 300
    patience: int = 40
    batch_size: int = 64
    lr: float = 3e-3
    weight_decay: float = 1e-5
    diff_weight: float = 4.0
    rank_weight: float = 4.0
    fractions: tuple[float, float] = (0.7, 0.15)


def _norms(graphs: Sequence[MissionGraph], idx: np.ndarray) -> tuple[np.ndarray, ...]:
    xs = np.concatenate([graphs[i].x for i in idx])
    gs = np.stack([graphs[i].g for i in idx])
    return xs.mean(0), np.maximum(xs.std(0), 1e-6), gs.mean(0), np.maximum(gs.std(0), 1e-6)


def _loss(pred: torch.Tensor, y: torch.Tensor, cfg: TrainConfig, temp: float) -> torch.Tensor:
    """MSE on the scores + MSE on their differences + cross-entropy of a softmax over the
    heuristics against the (tied) best ones: the last two train the selection itself."""
    mse = ((pred - y) ** 2).mean()
    dp, dy = pred - pred.mean(1, keepdim=True), y - y.mean(1, keepdim=True)
    best = (y >= y.max(1, keepdim=True).values - 1e-7).float()
    target = best / best.sum(1, keepdim=True)
    ce = -(target * torch.log_softmax(pred / temp, dim=1)).sum(1).mean()
    return mse + cfg.diff_weight * ((dp - dy) ** 2).mean() + cfg.rank_weight * temp * ce


def rank_temperature(y: np.ndarray) -> float:
    """Softmax temperature of the ranking loss: the median gap between the best and the mean
    heuristic (standardised units), so the loss is sensitive at the scale of real differences."""
    gap = y.max(axis=1) - y.mean(axis=1)
    return float(max(np.median(gap), 1e-4))


def _predict(model: TorchGCN, batches: list[tuple[torch.Tensor, ...]]) -> torch.Tensor:
    with torch.no_grad():
        return torch.cat([model(*b[:4]) for b in batches])


def _batches(graphs: Sequence[MissionGraph], y: np.ndarray, idx: np.ndarray, size: int) -> list:
    out = []
    for s in range(0, len(idx), size):
        part = idx[s : s + size]
        out.append(pad_batch([graphs[i] for i in part]) + (torch.as_tensor(y[part], dtype=torch.float32),))
    return out


def _epoch(model: TorchGCN, opt: torch.optim.Optimizer, batches: list, cfg: TrainConfig, temp: float) -> float:
    """One pass over the training batches; the summed loss weighted by batch size."""
    model.train()
    total = 0.0
    for b in batches:
        opt.zero_grad()
        loss = _loss(model(*b[:4]), b[4], cfg, temp)
        loss.backward()
        opt.step()
        total += loss.item() * len(b[4])
    return total


def _train_loop(
    model: TorchGCN,
    graphs: Sequence[MissionGraph],
    y: np.ndarray,
    split: tuple[np.ndarray, ...],
    cfg: TrainConfig,
    rng: np.random.Generator,
    progress: Callable | None,
) -> tuple[float, list]:
    """Adam with ReduceLROnPlateau and early stopping; leaves the best-validation state loaded."""
    tr, va = split[0], split[1]
    temp = rank_temperature(y[tr])
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=cfg.patience // 3)
    val_b = _batches(graphs, y, va, 256)
    yv = torch.as_tensor(y[va], dtype=torch.float32)
    best, best_state, since, history = np.inf, None, 0, []
    for epoch in range(cfg.epochs):
        total = _epoch(model, opt, _batches(graphs, y, rng.permutation(tr), cfg.batch_size), cfg, temp)
        model.eval()
        vloss = float(_loss(_predict(model, val_b), yv, cfg, temp))
        sched.step(vloss)
        history.append((total / len(tr), vloss))
        if progress:
            progress(epoch, total / len(tr), vloss)
        if vloss < best - 1e-6:
            best, since = vloss, 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    assert best_state is not None  # the first epoch always improves on infinity
    model.load_state_dict(best_state)
    model.eval()
    return best, history


def fit(
    graphs: Sequence[MissionGraph],
    scores: np.ndarray,
    cfg: TrainConfig,
    progress: Callable[[int, float, float], None] | None = None,
) -> dict[str, Any]:
    """Train on ``graphs`` with real ``scores`` (K, 4); return the model, arrays, test metrics, history."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    scale = np.array([gr.scale for gr in graphs])
    tr, va, te = split_indices(len(graphs), cfg.fractions, rng)
    yn = scores / scale[:, None]
    y_mean, y_std = float(yn[tr].mean()), float(max(yn[tr].std(), 1e-6))
    y = (yn - y_mean) / y_std
    model = TorchGCN()
    for name, arr in zip(("x_mean", "x_std", "g_mean", "g_std"), _norms(graphs, tr)):
        getattr(model, name).copy_(torch.as_tensor(arr, dtype=torch.float32))
    model.y_mean.fill_(y_mean)
    model.y_std.fill_(y_std)
    best, history = _train_loop(model, graphs, y, (tr, va, te), cfg, rng, progress)
    pred_te = _predict(model, _batches(graphs, y, te, 256)).double().numpy()
    metrics = selection_metrics((pred_te * y_std + y_mean) * scale[te][:, None], scores[te])
    metrics.update(
        epochs=len(history),
        best_val_loss=best,
        train_s=round(time.perf_counter() - t0, 2),
        n_train=len(tr),
        n_val=len(va),
        n_test=len(te),
    )
    return {
        "model": model,
        "arrays": export_arrays(model),
        "metrics": metrics,
        "history": history,
        "split": {"train": tr, "val": va, "test": te},
    }


def train_and_save(
    records: Sequence[Record],
    out: str,
    cfg: TrainConfig,
    data_meta: dict[str, Any],
    progress: Callable[[int, float, float], None] | None = None,
    graphs: Sequence[MissionGraph] | None = None,
) -> dict[str, Any]:
    """Featurise ``records`` over all cores (unless their ``graphs`` are given), train, and write
    ``out`` (.npz) plus its JSON sidecar."""
    from .features import mission_graphs

    if graphs is None:
        graphs = mission_graphs([r.scenario for r in records])
    scores = np.array([r.scores for r in records], dtype=float)
    res = fit(graphs, scores, cfg, progress)
    meta = {
        "data": data_meta,
        "test_metrics": res["metrics"],
        "train_config": {k: v for k, v in vars(cfg).items()},
        "torch": torch.__version__,
    }
    save_weights(out, res["arrays"], meta)
    res["meta"] = meta
    return res
