"""The mission graph: scale-free node features, edges and the GCN's normalised adjacency.

Every agent builds the same graph from the announced mission (the scenario), so every agent
predicts the same scores and picks the same heuristic. The graph joins the paper's
*task-entity* graph (tasks linked to their nearest tasks) and *agent-entity* graph (each agent
linked to the tasks it can reach alone, within its energy budget and capabilities).

All features are dimensionless so that scaling a mission's space, rewards or energies by a
constant does not change them. Two length and value scales are used:

- ``L``: the diagonal of the bounding box of every start, end and task position (1 if zero).
- ``c``: the mean energy per distance over the agents (1 if zero); ``c * L`` is the cost of
  crossing the mission once, the natural unit of reward and energy.

Node features (``NODE_FEATURES``, one row per node: tasks first, then agents):

==  ==================  ===========================================================================
#   name                meaning (task node / agent node)
==  ==================  ===========================================================================
0   is_task             1 for a task, 0 for an agent
1   x                   position (task) or start (agent) minus the bounding-box centre, over ``L``
2   y                   same, second coordinate
3   z                   same, third coordinate (0 in 2-D)
4   value               task: ``log1p(reward / (c L))``; agent: 0
5   value_rel           task: ``reward / mean reward``; agent: 0
6   reach_cost          task: ``log1p(cheapest single-task round-trip energy / reward)`` over eligible
                        agents (``log1p(100)`` if nobody can reach it); agent: 0
7   nn_dist             task: distance to the nearest other task over ``L``;
                        agent: distance from start to the nearest eligible task over ``L``
8   budget              agent: ``log1p(energy / (epd L))`` (range in mission extents, unlimited = 5);
                        task: 0
9   budget_share        agent: energy range over an estimated tour of all tasks (``tsp_estimate``),
                        capped at 4; task: 0
10  capacity            agent: ``min(capacity, M) / (M / N)``, capped at 4; task: 0
11  returns             agent: 1 if it has an ``end`` point; task: 0
12  return_dist         agent: start-to-end distance over ``L``; task: 0
13  capability          task: share of agents able to do it; agent: share of tasks it can do
14  degree              node degree in the graph (without self loop) over 10
15  margin              task: ``(reward - c d_ins) / reward`` clipped to [-3, 1], where ``d_ins`` is the
                        detour of visiting it between its two nearest tasks (``nn1 + nn2 - d(n1, n2)``;
                        twice the nearest distance with fewer than 3 tasks): the H1 view; agent: 0
16  log_ratio           task: ``log(reward / (c d_ins))`` clipped to [-3, 5]: the H3 view; agent: 0
17  budget_local        agent: energy range over the team's share of the summed task detours
                        (``sum d_ins / N``), capped at 4; task: 0
==  ==================  ===========================================================================

Edges: each task is joined to its ``K_TASK`` nearest tasks (symmetrised); each agent is joined to
every task it is eligible for and can reach alone (``energy >= epd * (d(start, t) + d(t, end))``
and capacity >= 1). The adjacency used by the layers is ``D^-1/2 (A + I) D^-1/2``.

Graph features (``GRAPH_FEATURES``) are joined to the pooled vector (a documented deviation from
the paper: the pure GCN cannot see the mission's size once it mean-pools):
``log N``, ``log M``, ``log(M/N)``, mean task value, reward dispersion (std / mean), mean agent
budget, team budget over the tour estimate (capped at 4), team capacity over ``M`` (capped at 4),
share of reachable tasks, share of tasks whose reward exceeds their cheapest reach cost, share of
returning agents, mean capability match, mean nearest-task distance over ``L``, and the rest
listed in ``GRAPH_FEATURES``; then (version 2) the rollout features: for each heuristic the real
score of sequential greedy assignment (``algorithms.greedy``, computed by the lean kernel of
``algorithms.sga``) over the total reward, its shortfall from the best of the four, and 1
where it is the best (``_rollout_features``). The
winner among the heuristics follows the greedy dynamics, which mission statistics cannot resolve
(``docs/learned.md``, "What limits the selection").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..algorithms.sga import sga_scores
from ..core.heuristics import HEURISTICS
from ..core.model import Scenario

#: Bump whenever a feature, an edge rule or the normalisation changes (weights record it).
FEATURE_VERSION = 2
K_TASK = 4
UNLIMITED_RANGE = 5.0
NODE_FEATURES = (
    "is_task",
    "x",
    "y",
    "z",
    "value",
    "value_rel",
    "reach_cost",
    "nn_dist",
    "budget",
    "budget_share",
    "capacity",
    "returns",
    "return_dist",
    "capability",
    "degree",
    "margin",
    "log_ratio",
    "budget_local",
)
GRAPH_FEATURES = (
    (
        "log_agents",
        "log_tasks",
        "log_tasks_per_agent",
        "mean_value",
        "reward_dispersion",
        "mean_budget",
        "team_budget_share",
        "team_capacity",
        "reachable",
        "profitable",
        "returning",
        "capability",
        "mean_nn_dist",
        "profitable_local",
        "mean_margin",
        "mean_log_ratio",
        "std_log_ratio",
        "team_budget_local",
        "team_capacity_local",
        "budget_dispersion",
        "unlimited",
    )
    + tuple(f"sga_{h}" for h in HEURISTICS)
    + tuple(f"sga_gap_{h}" for h in HEURISTICS)
    + tuple(f"sga_best_{h}" for h in HEURISTICS)
)
N_NODE = len(NODE_FEATURES)
N_GRAPH = len(GRAPH_FEATURES)
#: Where the SGA rollout scores (``sga_H1``..``sga_H4``) sit in the graph features.
ROLLOUT = slice(GRAPH_FEATURES.index("sga_H1"), GRAPH_FEATURES.index("sga_H1") + len(HEURISTICS))


@dataclass(frozen=True)
class MissionGraph:
    """The GCN's input: node features ``x`` (n, N_NODE), normalised adjacency ``a_hat`` (n, n),
    graph features ``g`` (N_GRAPH,) and ``scale``, the mission's total reward, by which the
    model's normalised score predictions are multiplied back."""

    x: np.ndarray
    a_hat: np.ndarray
    g: np.ndarray
    scale: float
    n_tasks: int
    n_agents: int


def _extent(scn: Scenario) -> tuple[np.ndarray, float]:
    """Bounding-box centre and diagonal ``L`` of every position in the mission."""
    p = scn.problem
    pts = [p.task_pos, p.start] + [
        np.array([a.end for a in scn.agents if a.end is not None], float).reshape(-1, scn.dim)
    ]
    allp = np.concatenate(pts, axis=0)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    return (lo + hi) / 2.0, diag if diag > 0 else 1.0


def tsp_estimate(n_tasks: int, extent: float, dim: int) -> float:
    """Beardwood-Halton-Hammersley estimate of a tour through ``n_tasks`` points spread over a
    box of diagonal ``extent`` (0.7124 sqrt(n A) in 2-D), at least one crossing of the box."""
    side = extent / math.sqrt(dim)
    if dim == 2:
        est = 0.7124 * math.sqrt(max(n_tasks, 1) * side * side)
    else:
        est = 0.7124 * (max(n_tasks, 1) ** (2 / 3)) * side
    return max(est, extent)


def _single_trip_energy(scn: Scenario) -> np.ndarray:
    """(N, M) energy of the round trip start -> task (-> end); inf where not eligible."""
    p = scn.problem
    e = p.epd[:, None] * (p.dist_st + p.dist_te)
    ok = p.eligible & (p.capacity[:, None] >= 1)
    return np.where(ok, e, np.inf)


def reachable(trip: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """(N, M) bool: the agent can do the task alone within its budget."""
    return np.isfinite(trip) & (trip <= energy[:, None] * (1 + 1e-9))


def _adjacency(scn: Scenario, ctx: dict) -> np.ndarray:
    """Symmetric 0/1 adjacency (tasks first, then agents), without self loops."""
    p = scn.problem
    m, n = p.n_tasks, p.n_agents
    a = np.zeros((m + n, m + n))
    nbr = ctx["nbr"]
    if nbr.shape[1]:
        a[np.repeat(np.arange(m), nbr.shape[1]), nbr.ravel()] = 1.0
    a[m:, :m] = ctx["reach"]
    return np.maximum(a, a.T)


def normalise_adjacency(a: np.ndarray) -> np.ndarray:
    """The spectral GCN's propagation matrix ``D^-1/2 (A + I) D^-1/2``."""
    at = a + np.eye(a.shape[0])
    dinv = 1.0 / np.sqrt(at.sum(axis=1))
    return at * dinv[:, None] * dinv[None, :]


def _task_features(scn: Scenario, x: np.ndarray, ctx: dict) -> None:
    p = scn.problem
    m = p.n_tasks
    if m == 0:
        return
    r = p.reward
    x[:m, 0] = 1.0
    x[:m, 1 : 1 + scn.dim] = (p.task_pos - ctx["centre"]) / ctx["L"]
    x[:m, 4] = np.log1p(r / ctx["cL"])
    x[:m, 5] = r / max(float(r.mean()), 1e-12) if r.mean() > 0 else 0.0
    best = ctx["trip"].min(axis=0) if p.n_agents else np.full(m, np.inf)
    ratio = np.where(np.isfinite(best), best / np.maximum(r, 1e-12 * ctx["cL"]), 100.0)
    x[:m, 6] = np.log1p(np.minimum(ratio, 100.0))
    x[:m, 7] = ctx["d"].min(axis=1) / ctx["L"] if m > 1 else 0.0
    x[:m, 13] = p.eligible.mean(axis=0) if p.n_agents else 0.0
    cost = np.maximum(ctx["c"] * ctx["ins"], 1e-9 * ctx["cL"])
    safe_r = np.maximum(r, 1e-12 * ctx["cL"])
    x[:m, 15] = np.clip((r - cost) / safe_r, -3.0, 1.0)
    x[:m, 16] = np.clip(np.log(safe_r / cost), -3.0, 5.0)


def _agent_features(scn: Scenario, x: np.ndarray, ctx: dict) -> None:
    p = scn.problem
    m, n = p.n_tasks, p.n_agents
    rows = slice(m, m + n)
    x[rows, 1 : 1 + scn.dim] = (p.start - ctx["centre"]) / ctx["L"]
    rng_ = ctx["range"]
    x[rows, 8] = np.log1p(np.minimum(rng_ / ctx["L"], UNLIMITED_RANGE))
    x[rows, 9] = np.minimum(rng_ / ctx["tour"], 4.0)
    x[rows, 10] = np.minimum(np.minimum(p.capacity, m) / max(m / n, 1e-12), 4.0) if m else 0.0
    x[rows, 11] = p.has_end.astype(float)
    x[rows, 12] = p.dist_se / ctx["L"]
    if m:
        dd = np.where(p.eligible, p.dist_st, np.inf).min(axis=1)
        x[rows, 7] = np.where(np.isfinite(dd), dd, 0.0) / ctx["L"]
        x[rows, 13] = p.eligible.mean(axis=1)
        x[rows, 17] = np.minimum(rng_ / max(float(ctx["ins"].sum()) / n, 1e-12 * ctx["L"]), 4.0)


def _context(scn: Scenario) -> dict:
    """Shared scales: centre, L, c L, per-agent energy range (in distance), tour estimate."""
    p = scn.problem
    centre, L = _extent(scn)
    c = float(p.epd.mean()) if p.n_agents and p.epd.mean() > 0 else 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        rng_ = np.where(p.epd > 0, p.energy / np.where(p.epd > 0, p.epd, 1.0), np.inf)
    rng_ = np.where(np.isfinite(rng_), rng_, UNLIMITED_RANGE * L * 10)
    d, nbr = _neighbours(scn)
    trip = _single_trip_energy(scn)
    return {
        "centre": centre,
        "L": L,
        "c": c,
        "cL": c * L,
        "range": rng_,
        "d": d,
        "nbr": nbr,
        "ins": _detours(scn, L, d, nbr),
        "tour": tsp_estimate(p.n_tasks, L, scn.dim),
        "trip": trip,
        "reach": reachable(trip, p.energy),
    }


def _neighbours(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Task distances with an infinite diagonal, and each task's ``K_TASK`` nearest tasks."""
    m = scn.problem.n_tasks
    d = scn.problem.dist_tt + np.diag(np.full(m, np.inf))
    k = min(K_TASK, max(m - 1, 0))
    if k == 0:
        return d, np.zeros((m, 0), dtype=np.int64)
    idx = np.argpartition(d, k - 1, axis=1)[:, :k]
    order = np.lexsort((idx, np.take_along_axis(d, idx, axis=1)), axis=1)  # by distance, then index
    return d, np.take_along_axis(idx, order, axis=1)


def _detours(scn: Scenario, L: float, d: np.ndarray, nbr: np.ndarray) -> np.ndarray:
    """Per task: the detour of visiting it between its two nearest tasks (twice the nearest with
    fewer than 3 tasks, ``L`` with one task)."""
    m = d.shape[0]
    if m < 2:
        return np.full(m, L)
    rows = np.arange(m)
    n1 = d[rows, nbr[:, 0]]
    if m < 3:
        return 2.0 * n1
    return n1 + d[rows, nbr[:, 1]] - scn.problem.dist_tt[nbr[:, 0], nbr[:, 1]]


def _task_graph_features(scn: Scenario, x: np.ndarray, ctx: dict, g: np.ndarray, team: float) -> None:
    """Graph features 3, 4, 8, 9 and 11-18 (those that need tasks)."""
    p = scn.problem
    m = p.n_tasks
    r = p.reward
    r_mean = float(r.mean())
    g[3] = x[:m, 4].mean()
    g[4] = float(r.std()) / r_mean if r_mean > 0 else 0.0
    g[8] = ctx["reach"].any(axis=0).mean()
    g[9] = (ctx["trip"].min(axis=0) < r).mean()
    g[11] = p.eligible.mean()
    g[12] = x[:m, 7].mean()
    good = x[:m, 15] > 0
    n_good = int(good.sum())
    g[13], g[14] = n_good / m, x[:m, 15].mean()
    g[15], g[16] = x[:m, 16].mean(), x[:m, 16].std()
    need = float(ctx["ins"][good].sum())
    g[17] = min(team / need, 4.0) if need > 0 else 4.0
    g[18] = min(float(np.minimum(p.capacity, m).sum()) / max(n_good, 1), 4.0)


def _graph_features(scn: Scenario, x: np.ndarray, ctx: dict) -> np.ndarray:
    """The ``GRAPH_FEATURES`` vector."""
    p = scn.problem
    m, n = p.n_tasks, p.n_agents
    g = np.zeros(N_GRAPH)
    g[0], g[1], g[2] = math.log(n), math.log(max(m, 1)), math.log(max(m, 1) / n)
    team = float(np.minimum(ctx["range"], 1e12).sum())
    if m:
        _task_graph_features(scn, x, ctx, g, team)
    g[5] = x[m:, 8].mean()
    g[6] = min(team / ctx["tour"], 4.0)
    g[7] = min(float(np.minimum(p.capacity, m).sum()) / max(m, 1), 4.0)
    g[10] = p.has_end.mean()
    ok = np.isfinite(p.energy) & (p.epd > 0)
    finite = p.energy[ok] / p.epd[ok]
    f_mean = float(finite.mean()) if finite.size else 0.0
    g[19] = float(finite.std()) / f_mean if f_mean > 0 else 0.0
    g[20] = 1.0 - finite.size / n
    return g


def rollout_scores(scn: Scenario) -> np.ndarray:
    """Real score of sequential greedy assignment (SGA) with each heuristic (``HEURISTICS`` order).

    With every budget unlimited H4 equals H1 (``core.heuristics``), so its rollout is reused. The
    rollouts run on the lean SGA kernel of ``algorithms.sga`` (the same paths and scores as
    ``algorithms.greedy.solve_greedy`` and ``core.scoring.path_score``, bit for bit).
    """
    return sga_scores(scn.problem, HEURISTICS)


def _rollout_features(scn: Scenario, g: np.ndarray, scale: float) -> None:
    """The last ``3 len(HEURISTICS)`` graph features: each SGA score over the mission's total
    reward, its shortfall from the best of the four (0 for the best), and 1 where it is the
    best (ties within 1e-9 of the total reward included)."""
    k = len(HEURISTICS)
    r = rollout_scores(scn) / scale
    g[ROLLOUT] = r
    g[-2 * k : -k] = r - r.max()
    g[-k:] = (r >= r.max() - 1e-9).astype(float)


def mission_graph(scn: Scenario, rollouts: bool = True) -> MissionGraph:
    """Build the mission graph of ``scn`` (deterministic: a function of the mission only).

    ``rollouts=False`` leaves the rollout features at 0: only for timing the rest.
    """
    p = scn.problem
    m, n = p.n_tasks, p.n_agents
    ctx = _context(scn)
    x = np.zeros((m + n, N_NODE))
    _task_features(scn, x, ctx)
    _agent_features(scn, x, ctx)
    a = _adjacency(scn, ctx)
    x[:, 14] = a.sum(axis=1) / 10.0
    g = _graph_features(scn, x, ctx)
    scale = float(p.reward.sum()) if m and p.reward.sum() > 0 else 1.0
    if rollouts:
        _rollout_features(scn, g, scale)
    return MissionGraph(x=x, a_hat=normalise_adjacency(a), g=g, scale=scale, n_tasks=m, n_agents=n)


def mission_graphs(
    scenarios: list[Scenario], workers: int | None = None, progress: Callable[[int], None] | None = None
) -> list[MissionGraph]:
    """``mission_graph`` of many scenarios, in order, over ``workers`` processes (default: all
    cores; inline below 32 scenarios); the SGA rollouts make featurising a dataset worth spreading."""
    from .parallel import imap

    if len(scenarios) < 32:
        workers = 1
    return list(imap(mission_graph, scenarios, workers, chunksize=16, progress=progress))
