"""Communication graphs: which agents hear which (shared by the simulator and the daemons).

Specs: ``full``, ``ring``, ``line``, ``star`` (agent 0 is the hub) and ``geometric:RANGE``
(agents whose start positions lie within RANGE of each other are linked).
"""

from __future__ import annotations

import numpy as np

TOPOLOGIES = ("full", "ring", "line", "star", "geometric:RANGE")


def parse_topology(spec: str) -> tuple[str, float | None]:
    """Split ``spec`` into its kind and range; raise ValueError naming the problem."""
    kind, _, arg = spec.partition(":")
    if kind in ("full", "ring", "line", "star") and not arg:
        return kind, None
    if kind == "geometric":
        try:
            rng = float(arg)
        except ValueError:
            raise ValueError(f"topology: geometric needs a range, as geometric:RANGE (got '{spec}')") from None
        if not rng > 0:
            raise ValueError(f"topology: geometric range must be > 0 (got {arg})")
        return kind, rng
    raise ValueError(f"topology: unknown '{spec}' (choose from {', '.join(TOPOLOGIES)})")


def adjacency(spec: str, n: int, positions: np.ndarray | None = None) -> np.ndarray:
    """Symmetric boolean (n, n) adjacency without self-loops for topology ``spec``."""
    kind, rng = parse_topology(spec)
    a = np.zeros((n, n), dtype=bool)
    idx = np.arange(n)
    if kind == "full":
        a[:] = True
    elif kind in ("ring", "line") and n > 1:
        a[idx[:-1], idx[1:]] = True
        if kind == "ring" and n > 2:
            a[n - 1, 0] = True
    elif kind == "star":
        a[0, :] = True
    elif kind == "geometric":
        if positions is None:
            raise ValueError("topology: geometric needs agent positions")
        p = np.asarray(positions, dtype=float)
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
        a = d <= rng
    a = a | a.T
    np.fill_diagonal(a, False)
    return a


def diameter(adj: np.ndarray) -> int | None:
    """Hop diameter of the graph, or None when it is disconnected."""
    n = adj.shape[0]
    if n <= 1:
        return 0
    if adj.sum() == n * (n - 1):
        return 1
    from scipy.sparse import csr_matrix  # scipy loads in ~0.3 s: only when a real graph is analysed
    from scipy.sparse.csgraph import connected_components, shortest_path

    graph = csr_matrix(adj.astype(np.int8))
    n_comp, _ = connected_components(graph, directed=False)
    if n_comp > 1:
        return None
    hops = shortest_path(graph, unweighted=True, directed=False)
    return int(hops.max())


def components(adj: np.ndarray) -> list[list[int]]:
    """The connected components, each a sorted list of agent indices."""
    n = adj.shape[0]
    if n and adj.sum() == n * (n - 1):
        return [list(range(n))]
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    _, labels = connected_components(csr_matrix(adj.astype(np.int8)), directed=False)
    return [sorted(np.flatnonzero(labels == c).tolist()) for c in range(labels.max() + 1)] if len(labels) else []
