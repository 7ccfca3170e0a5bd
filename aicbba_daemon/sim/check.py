"""Independent checks of a simulated run: conflict-free agreement within every connected component.

Used by the seeded campaigns in the tests: a run passes when, in each component of live agents,
every agent holds identical winners and bids (y, z), no task is claimed by two agents of the
component, each agent's path holds exactly the tasks the agreed winners give it and is feasible,
the reported paths lose a task only to a claim of another component, and (connected) the score
recomputed from the agents' own paths equals the score of the reported paths.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..core.cbba import DONE_BID
from ..core.model import Problem, relocated
from ..core.scoring import evaluate, path_problems, path_score
from .simulator import SimOutcome


def seen_from(problem: Problem, out: SimOutcome, reports: Mapping[int, tuple[Sequence[float], float]]) -> list[Problem]:
    """Each agent's problem as its robot reported itself (``reports``: agent -> position, energy
    left; ``core.model.relocated``), its done tasks read from its own (y, z): a claim of
    ``DONE_BID`` or more that names it; the mission's problem for an agent without a report."""
    seen = [problem] * problem.n_agents
    for i, (pos, energy) in reports.items():
        st = out.states[i]
        passed = np.flatnonzero((st.y >= DONE_BID) & (st.z == i)).tolist()
        seen[i] = relocated(problem, i, pos, energy, passed=passed)
    return seen


def component_problems(
    problem: Problem, out: SimOutcome, reports: Mapping[int, tuple[Sequence[float], float]] | None = None
) -> list[str]:
    """Why ``out`` is not a conflict-free agreement per component (empty when it is); with
    ``reports`` (robots' positions and energy left), each reported agent's path is judged and
    scored from there (:func:`seen_from`)."""
    seen = seen_from(problem, out, reports or {})
    bad: list[str] = []
    for comp in out.components:
        ref = out.states[comp[0]]
        for i in comp[1:]:
            st = out.states[i]
            if not (np.array_equal(st.z, ref.z) and np.array_equal(st.y, ref.y)):
                diff = np.flatnonzero((st.z != ref.z) | (st.y != ref.y))
                bad.append(f"component {comp}: agents {comp[0]} and {i} disagree on tasks {diff[:5].tolist()}")
        held: dict[int, int] = {}
        for i in comp:
            st = out.states[i]
            for j in st.path:
                if j in held:
                    bad.append(f"component {comp}: task {j} in the paths of agents {held[j]} and {i}")
                held[j] = i
            if set(st.path) != set(np.flatnonzero(ref.z == i).tolist()):
                bad.append(f"agent {i}: path {list(st.path)} is not what the agreed winners give it")
            bad += [f"agent {i}: {p}" for p in path_problems(seen[i], i, st.path)]
    comp_of = {i: n for n, c in enumerate(out.components) for i in c}
    for i, n in comp_of.items():  # the reported path may lose a task only to another component's claim
        lost = [j for j in out.states[i].path if j not in out.paths[i]]
        alone = [j for j in lost if not any(j in out.states[g].path for g, m in comp_of.items() if m != n)]
        if alone:
            bad.append(f"agent {i}: the reported path drops tasks {alone} that no other component claims")
    if len(out.components) == 1:
        own = sum(path_score(seen[i], i, out.states[i].path) for i in out.components[0])
        reported = evaluate(problem, out.paths).score
        if reports:  # the live agents' (an agent that left reports no route home from where it was)
            reported = sum(path_score(seen[i], i, out.paths[i]) for i in out.components[0])
        if not np.isclose(own, reported, rtol=1e-9, atol=1e-9):
            bad.append(f"score: agents' own paths score {own:.6g}, the reported paths {reported:.6g}")
    return bad
