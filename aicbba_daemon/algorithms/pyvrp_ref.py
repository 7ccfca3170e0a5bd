"""The centralised reference: the problem of docs/formats.md as a prize-collecting VRP for PyVRP.

PyVRP (Wouters et al., 2024) runs hybrid genetic search for a given time. The mapping:

- one vehicle per agent, starting at its own start depot and ending at its own end depot (an
  open path's end depot is zero distance from everywhere);
- every task is an optional client whose prize is its reward, with a delivery of 1 against the
  agent's capacity;
- distances are energies: agent ``i``'s routing profile holds ``epd_i * distance``, so the budget
  is the profile's maximum distance and the unit distance cost is 1. PyVRP then minimises the
  energy used plus the rewards left uncollected, which is the score of docs/formats.md negated
  (up to the constant sum of rewards);
- capabilities: a task agent ``i`` cannot do is at a prohibitive distance in its profile.
  Agents with the same energy per distance and the same capabilities share a profile.

PyVRP computes in integers: energies and rewards are scaled by a power of ten and energies are
rounded up, so every route PyVRP finds feasible is feasible in real numbers too. The result is
still checked and, should a route break a limit anyway, its least valuable tasks are dropped until
it holds (a safety net; it should not happen). Supports PyVRP 0.11 (the last release for Python
3.10) and the later releases with separate locations (0.12 on).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.model import Problem, Scenario
from ..core.scoring import path_problems, path_score

#: Default search time, in seconds.
DEFAULT_TIME_LIMIT = 2.0
#: The extra that installs PyVRP (pyproject.toml).
EXTRA = 'pip install ".[pyvrp]" (in the checkout)'


class MissingExtraError(ValueError):
    """PyVRP is not installed (the message names the extra that installs it)."""


def import_pyvrp() -> Any:
    """The ``pyvrp`` module, or :class:`MissingExtraError` naming the extra that installs it."""
    try:
        import pyvrp
        import pyvrp.stop
    except ImportError as exc:
        raise MissingExtraError(f"algorithm: pyvrp needs the optional extra: {EXTRA} ({exc})") from None
    return pyvrp


def _scale(problem: Problem) -> float:
    """A power of ten that keeps every scaled sum well inside PyVRP's integer range; at most 1000 (a
    larger scale pushes its penalties to their bound and it misses feasible optima)."""
    finite = problem.energy[np.isfinite(problem.energy)]
    legs = [problem.dist_tt.max(initial=0.0), problem.dist_st.max(initial=0.0), problem.dist_te.max(initial=0.0)]
    biggest = float(problem.reward.sum()) + (problem.n_tasks + 2) * max(legs) * float(problem.epd.max(initial=1.0))
    biggest = max(biggest, float(finite.max(initial=0.0)), 1.0)
    return float(10 ** min(3, math.floor(math.log10(1e11 / biggest))))


def _base_matrix(problem: Problem) -> np.ndarray:
    """Distances between the locations ``[starts..., ends..., tasks...]`` (unused pairs: 0)."""
    n, m = problem.n_agents, problem.n_tasks
    out = np.zeros((2 * n + m, 2 * n + m))
    agents = np.arange(n)
    out[2 * n :, 2 * n :] = problem.dist_tt
    out[agents, 2 * n :] = problem.dist_st
    out[2 * n :, n + agents] = problem.dist_te.T  # zero for open paths
    out[agents, n + agents] = problem.dist_se
    return out


def _profiles(problem: Problem, scale: float) -> tuple[list[np.ndarray], list[int]]:
    """One integer energy matrix per (energy per distance, capabilities) class, and each agent's class."""
    n = problem.n_agents
    base = _base_matrix(problem)
    prohibitive = int(math.ceil(float(problem.reward.sum()) * scale)) + 1
    classes: dict[tuple[float, bytes], int] = {}
    matrices: list[np.ndarray] = []
    of_agent = []
    for i in range(n):
        key = (float(problem.epd[i]), problem.eligible[i].tobytes())
        if key not in classes:
            classes[key] = len(matrices)
            mat = np.ceil(base * problem.epd[i] * scale).astype(np.int64)
            mat[:, 2 * n :][:, ~problem.eligible[i]] = prohibitive
            np.fill_diagonal(mat, 0)
            matrices.append(mat)
        of_agent.append(classes[key])
    return matrices, of_agent


def _data(pyvrp: Any, problem: Problem, scale: float) -> Any:
    """The PyVRP ``ProblemData`` of ``problem``, in either of PyVRP's two constructor forms."""
    n, m = problem.n_agents, problem.n_tasks
    matrices, of_agent = _profiles(problem, scale)
    prizes = [int(round(float(r) * scale)) for r in problem.reward]
    vehicles = []
    for i in range(n):
        budget = problem.energy[i]
        vehicles.append(
            pyvrp.VehicleType(
                num_available=1,
                capacity=[int(problem.capacity[i])],
                start_depot=i,
                end_depot=n + i,
                max_distance=int(math.floor(budget * scale)) if math.isfinite(budget) else np.iinfo(np.int64).max,
                unit_distance_cost=1,
                profile=of_agent[i],
            )
        )
    durations = [np.zeros_like(mat) for mat in matrices]
    opt = {"delivery": [1], "required": False}
    if hasattr(pyvrp, "Location"):  # PyVRP >= 0.12: locations apart from depots and clients
        locations = [pyvrp.Location(0.0, 0.0) for _ in range(2 * n + m)]
        depots = [pyvrp.Depot(k) for k in range(2 * n)]
        clients = [pyvrp.Client(2 * n + j, prize=prizes[j], **opt) for j in range(m)]
        return pyvrp.ProblemData(locations, clients, depots, vehicles, matrices, durations)
    depots = [pyvrp.Depot(0, 0) for _ in range(2 * n)]
    clients = [pyvrp.Client(0, 0, prize=prizes[j], **opt) for j in range(m)]
    return pyvrp.ProblemData(clients, depots, vehicles, matrices, durations)


def _route_tasks(route: Any, n_depots: int) -> list[int]:
    if hasattr(route, "visits"):  # PyVRP 0.11: location indices, clients after the depots
        return [int(v) - n_depots for v in route.visits()]
    return [int(a.idx) for a in route.schedule() if a.is_client()]


def _repair(problem: Problem, i: int, path: list[int]) -> list[int]:
    """Drop the task whose removal costs the least until agent ``i``'s path is feasible."""
    while path and path_problems(problem, i, path):
        drops = [path[:k] + path[k + 1 :] for k in range(len(path))]
        path = max(drops, key=lambda p: path_score(problem, i, p))
    return path


def solve_pyvrp(scn: Scenario, time_limit: float = DEFAULT_TIME_LIMIT, seed: int = 0) -> list[list[int]]:
    """The best allocation PyVRP's hybrid genetic search finds in ``time_limit`` seconds.

    Parameters
    ----------
    scn : Scenario
        The scenario (any size).
    time_limit : float
        Search time in seconds (> 0).
    seed : int
        PyVRP's random seed.

    Returns
    -------
    list[list[int]]
        One feasible path per agent (task indices in execution order).

    Raises
    ------
    MissingExtraError
        When PyVRP is not installed.
    ValueError
        When ``time_limit`` is not a positive number.
    """
    if not (time_limit > 0 and math.isfinite(time_limit)):
        raise ValueError(f"time_limit: must be a positive number of seconds (got {time_limit})")
    pyvrp = import_pyvrp()
    problem = scn.problem
    paths: list[list[int]] = [[] for _ in range(problem.n_agents)]
    if problem.n_tasks == 0 or problem.n_agents == 0:
        return paths
    data = _data(pyvrp, problem, _scale(problem))
    result = pyvrp.solve(data, pyvrp.stop.MaxRuntime(time_limit), seed=seed, display=False)
    for route in result.best.routes():
        i = int(route.vehicle_type())
        paths[i] = _repair(problem, i, _route_tasks(route, 2 * problem.n_agents))
    return paths
