"""Prim's-MST allocation, the baseline of Lagoudakis et al., "Auction-based multi-robot routing",
Robotics: Science and Systems (RSS) 2005 ("PRIM ALLOCATION").

Each robot grows a tree rooted at its start. Each round the globally cheapest edge
(cost ``epd_i * distance``) from any node of any robot's tree to an unallocated task wins (ties:
lower robot index, then lower task index) and the task joins that robot's tree; the robots
together build a minimum spanning forest. A robot's route is the depth-first preorder of its tree,
children visited in order of their edge cost (ties: lower task index), then its ``end`` if it has
one; by the triangle inequality that route costs at most twice the tree.

Feasibility: a connection is allowed only when the resulting route respects the robot's energy
budget, capacity and capability (:func:`scoring.path_problems`); otherwise that (robot, task) pair
is excluded for good and the next cheapest edge is taken. Prim ignores rewards, which is the
baseline's nature: it allocates every task it can feasibly allocate, even when a task's reward
is below the energy it costs (such tasks lower the score). ``O((M + R) (N M + M log M))`` time for
``R <= N M`` refused (robot, task) pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.model import Problem, Scenario
from ..core.scoring import path_problems


def preload() -> None:
    """Import scipy's graph routines now (about 0.3 s, once per process), so that a timed run
    measures the allocation's work and not the import."""
    import scipy.sparse.csgraph  # noqa: F401


@dataclass
class _Tree:
    """One robot's tree: node 0 is its start, then tasks in joining order with parent and edge cost."""

    tasks: list[int] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)  # -1 = the start (root)
    costs: list[float] = field(default_factory=list)

    def route(self) -> list[int]:
        """Depth-first preorder of the tasks, children in order of (edge cost, task index)."""
        from scipy.sparse import csr_matrix  # imported here: scipy costs ~0.3 s of start-up
        from scipy.sparse.csgraph import depth_first_order

        k = len(self.tasks)
        if k == 0:
            return []
        # number nodes by (edge cost, task) rank so that sorted CSR indices give the child order
        rank = sorted(range(k), key=lambda e: (self.costs[e], self.tasks[e]))
        node = {self.tasks[e]: r + 1 for r, e in enumerate(rank)}
        rows = [0 if p < 0 else node[p] for p in self.parents]
        cols = [node[t] for t in self.tasks]
        graph = csr_matrix((np.ones(k), (rows, cols)), shape=(k + 1, k + 1))
        graph.sort_indices()
        order = depth_first_order(graph, 0, directed=True, return_predecessors=False)
        task_of = {n: t for t, n in node.items()}
        return [task_of[int(n)] for n in order[1:]]

    def with_task(self, task: int, parent: int, cost: float) -> _Tree:
        """A copy of the tree with ``task`` joined to node ``parent`` (a task, or -1 for the start)."""
        return _Tree(self.tasks + [task], self.parents + [parent], self.costs + [cost])


def _initial_edges(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cheapest edge cost and its tree node per (robot, task) at the start, and the exclusion mask."""
    excluded = ~problem.eligible.copy()
    excluded |= (problem.capacity <= 0)[:, None]
    cost = problem.epd[:, None] * problem.dist_st
    cost[excluded] = np.inf
    via = np.full(cost.shape, -1, dtype=np.int64)
    return cost, via, excluded


def solve_prim(scn: Scenario) -> list[list[int]]:
    """Allocate tasks by Prim's minimum spanning forest, one tree per robot (Lagoudakis et al. 2005).

    Parameters
    ----------
    scn : Scenario
        The scenario.

    Returns
    -------
    list[list[int]]
        One route per agent: task indices in depth-first preorder of the agent's tree.
        Every route is feasible; tasks no robot can feasibly take stay unassigned.
    """
    problem = scn.problem
    n, m = problem.n_agents, problem.n_tasks
    trees = [_Tree() for _ in range(n)]
    cost, via, excluded = _initial_edges(problem)
    free = np.ones(m, dtype=bool)
    while m:
        live = np.where(free[None, :], cost, np.inf)
        k = int(np.argmin(live))  # row-major: ties go to the lower robot, then the lower task
        i, j = divmod(k, m)
        if not np.isfinite(live[i, j]):
            break
        grown = trees[i].with_task(j, int(via[i, j]), float(cost[i, j]))
        if path_problems(problem, i, grown.route()):
            excluded[i, j] = True
            cost[i, j] = np.inf
            continue
        trees[i], free[j] = grown, False
        if len(grown.tasks) >= problem.capacity[i]:
            excluded[i] = True
            cost[i] = np.inf
            continue
        new = problem.epd[i] * problem.dist_tt[j]
        better = (new < cost[i]) & ~excluded[i]
        cost[i, better] = new[better]
        via[i, better] = j
    return [t.route() for t in trees]
