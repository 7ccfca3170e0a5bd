"""The in-process figure of issue 8: 1000 seeded runs at 50 % drop on random topologies.

Each seed draws a small scenario (3-8 agents, 4-15 tasks) of one generator family, a heuristic
H1..H4 and a communication graph: a geometric range over the start points, a ring, a line, or
random edges (connected or not). Every run must end, before the round cap, in conflict-free
agreement within each connected component (``aicbba_daemon.sim.check``). The counts are
printed (``pytest -s`` shows them).
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.sim.check import component_problems
from aicbba_daemon.sim.simulator import SimConfig, simulate
from aicbba_daemon.transport.topology import adjacency

RUNS = 1000
HEURISTICS = ("H1", "H2", "H3", "H4")


def random_graph(rng: np.random.Generator, n: int, start: np.ndarray) -> tuple[str, np.ndarray]:
    """A topology kind and its adjacency: geometric, ring, line or random edges."""
    kind = ("geometric", "ring", "line", "edges")[int(rng.integers(4))]
    if kind == "geometric":
        spec = f"geometric:{rng.uniform(15.0, 90.0):.1f}"
        return kind, adjacency(spec, n, start)
    if kind in ("ring", "line"):
        return kind, adjacency(kind, n)
    upper = np.triu(rng.random((n, n)) < rng.uniform(0.15, 0.7), 1)
    return kind, upper | upper.T


def run_seed(seed: int) -> tuple[dict, list[str]]:
    """One campaign run: what was drawn, and the check's complaints (empty when it passed)."""
    rng = np.random.default_rng([seed, 8])
    family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    n, m = int(rng.integers(3, 9)), int(rng.integers(4, 16))
    heuristic = HEURISTICS[seed % 4]
    scn = generate(family, n, m, seed)
    kind, adj = random_graph(rng, n, scn.problem.start)
    cfg = SimConfig(drop=0.5, seed=seed, delay=int(rng.integers(0, 2)))
    out = simulate(scn.problem, heuristic, cfg, graph=adj)
    problems = component_problems(scn.problem, out)
    if not out.settled:
        problems.append(f"not settled after {out.rounds} rounds (the round cap)")
    info = {"kind": kind, "connected": out.connected, "heuristic": heuristic, "rounds": out.rounds}
    return info, problems


def test_thousand_runs_at_half_drop_agree_within_every_component() -> None:
    """1000 seeds, 50 % drop (plus 0-1 rounds of delay on half of them): 100 % conflict-free
    agreement within each connected component, connected and disconnected graphs alike."""
    t0 = time.perf_counter()
    kinds: Counter[str] = Counter()
    split = 0
    failures = []
    for seed in range(RUNS):
        info, problems = run_seed(seed)
        kinds[info["kind"]] += 1
        split += not info["connected"]
        if problems:
            failures.append((seed, info, problems[:3]))
    wall = time.perf_counter() - t0
    print(
        f"\n{RUNS} runs at drop 0.5: {RUNS - len(failures)} conflict-free agreements per component, "
        f"{len(failures)} failures; {split} disconnected graphs; topologies {dict(kinds)}; {wall:.1f} s"
    )
    assert failures == []
    assert split > 50 and len(kinds) == 4  # the campaign covers both kinds of graph
