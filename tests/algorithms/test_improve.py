"""The improvement phase (aicbba_daemon.algorithms.improve, moves, route): every step keeps the
allocation feasible and conflict-free and raises the score by exactly the bids' gains; the same
input gives the same result; hand cases for the depot's insertion chain and each move kind."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from allocations import random_allocation  # tests/algorithms is on sys.path (pytest prepend)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicbba_daemon.algorithms.improve import apply_moves, improve_paths, propose, resolve
from aicbba_daemon.algorithms.legs import detours, grown, leg
from aicbba_daemon.algorithms.moves import Move
from aicbba_daemon.algorithms.phase import PhaseAgent, from_wire, verify
from aicbba_daemon.algorithms.route import resequence
from aicbba_daemon.algorithms.view import view
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import Problem, Scenario
from aicbba_daemon.core.scoring import evaluate, path_length
from aicbba_daemon.core.validate import scenario_from_dict
from aicbba_daemon.sim.simulator import SimConfig
from aicbba_daemon.solve import solve

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check(problem: Problem, paths: list[list[int]]) -> float:
    ev = evaluate(problem, paths)
    assert ev.feasible and ev.conflicts == 0, ev.problems
    return ev.score


@SETTINGS
@given(
    family=st.sampled_from(FAMILIES),
    n=st.integers(1, 5),
    m=st.integers(0, 18),
    seed=st.integers(0, 10_000),
    start=st.sampled_from(["random", "cbba"]),
)
def test_every_round_keeps_the_allocation_feasible_and_raises_the_score_by_its_gains(
    family: str, n: int, m: int, seed: int, start: str
) -> None:
    scn = generate(family, n, m, seed=seed)
    p = scn.problem
    if start == "cbba":
        paths = [[scn.task_index[t] for t in scn_path] for scn_path in solve(scn, "cbba", "H3").assignment.values()]
    else:
        paths = random_allocation(p, np.random.default_rng(seed))
    score = check(p, paths)
    for _ in range(200):
        paths = [resequence(p, i, path) for i, path in enumerate(paths)]
        assert check(p, paths) >= score - 1e-9  # re-sequencing never lowers the score
        score = check(p, paths)
        known = view(p, paths)
        accepted = resolve([propose(p, paths, i, known) for i in range(n)])
        if not accepted:
            break
        for move in accepted:  # each bid's gain is exact on its own
            alone = check(p, apply_moves(paths, [move]))
            assert alone == pytest.approx(score + move.gain, abs=1e-6)
            assert move.gain > 0
        agents = [a for m_ in accepted for a, _ in m_.changes()]
        assert len(agents) == len(set(agents))  # accepted bids touch disjoint agents
        new = check(p, apply_moves(paths, accepted))
        assert new == pytest.approx(score + sum(m_.gain for m_ in accepted), abs=1e-6)
        paths, score = apply_moves(paths, accepted), new
    else:
        pytest.fail("the phase did not end")


@SETTINGS
@given(family=st.sampled_from(FAMILIES), n=st.integers(1, 5), m=st.integers(0, 25), seed=st.integers(0, 10_000))
def test_the_phase_never_lowers_the_score_and_the_same_input_gives_the_same_result(
    family: str, n: int, m: int, seed: int
) -> None:
    scn = generate(family, n, m, seed=seed)
    paths = random_allocation(scn.problem, np.random.default_rng(seed))
    a = improve_paths(scn.problem, paths)
    b = improve_paths(scn.problem, paths)
    assert a.paths == b.paths and a.moves == b.moves and a.rounds == b.rounds
    assert a.score_before == pytest.approx(check(scn.problem, paths))
    assert check(scn.problem, a.paths) == pytest.approx(a.score_after)
    assert a.score_after >= a.score_before - 1e-9


@SETTINGS
@given(k=st.integers(0, 7), seed=st.integers(0, 10_000), family=st.sampled_from(["uniform", "depot", "loose"]))
def test_short_paths_are_ordered_exactly(k: int, seed: int, family: str) -> None:
    scn = generate(family, 1, 8, seed=seed)
    p = scn.problem
    path = list(np.random.default_rng(seed).permutation(8)[:k])
    best = min(path_length(p, 0, list(o)) for o in itertools.permutations(path)) if k else path_length(p, 0, [])
    got = resequence(p, 0, path)
    assert sorted(got) == sorted(path)
    assert path_length(p, 0, got) == pytest.approx(best)


def test_warm_builds_every_exact_order_table_once() -> None:
    """``route.warm`` (a daemon's start) builds the tables the exact ordering reads: every order
    of 1..EXACT_MAX tasks exactly once, between the start (0) and the end (k + 1)."""
    from aicbba_daemon.algorithms import route

    route._orders.cache_clear()
    route.warm()
    assert route._orders.cache_info().currsize == route.EXACT_MAX
    for k in range(1, route.EXACT_MAX + 1):
        full, src, dst = route._orders(k)
        assert {tuple(r) for r in full[:, 1:-1]} == set(itertools.permutations(range(1, k + 1)))
        assert len(full) == len(set(map(tuple, full))) and (full[:, 0] == 0).all() and (full[:, -1] == k + 1).all()
        assert (src == full[:, :-1]).all() and (dst == full[:, 1:]).all()
    assert route._orders.cache_info().misses == route.EXACT_MAX  # the loop above built nothing again


def hand(agents: list[dict], tasks: list[tuple[float, float, float]]) -> Scenario:
    docs = [{"id": f"a{i}", **a} for i, a in enumerate(agents)]
    tdocs = [{"id": f"t{j}", "position": [x, y], "reward": r} for j, (x, y, r) in enumerate(tasks)]
    return scenario_from_dict({"version": 1, "name": "hand", "agents": docs, "tasks": tdocs})


def test_an_insertion_chain_opens_a_tour_from_a_depot_that_no_single_task_pays_for() -> None:
    """From a depot at the origin, each task's round trip (20-24) costs more than its reward (15),
    so CBBA's H1 bids nothing; the three together cost 24 for 45. The phase takes them."""
    scn = hand([{"start": [0, 0], "end": [0, 0], "energy": 100.0}], [(10, 0, 15.0), (11, 0, 15.0), (12, 0, 15.0)])
    plain = solve(scn, "cbba", "H1")
    assert plain.tasks_assigned == 0
    res = solve(scn, "cbba", "H1", improve=True)
    assert sorted(res.assignment["a0"]) == ["t0", "t1", "t2"]  # either way round
    assert res.score == pytest.approx(45 - 24)
    phase = res.metrics["improve"]
    assert phase["score_before"] == pytest.approx(plain.score) and phase["score_after"] == pytest.approx(res.score)
    assert phase["moves"]["insert"] == 1 and phase["rounds"] == 2 and phase["messages_sent"] == 0


def test_a_relocation_moves_a_task_to_the_agent_that_does_it_cheaper() -> None:
    """a0 (a round trip from the origin) detours out to t0 between t1 and t2, which no order of
    its tasks avoids; a1 sits next to t0 (an open path)."""
    scn = hand([{"start": [0, 0], "end": [0, 0]}, {"start": [50, 0]}], [(49, 0, 100.0), (1, 0, 10.0), (0, 1, 10.0)])
    out = improve_paths(scn.problem, [[1, 0, 2], []])
    assert out.paths in ([[1, 2], [0]], [[2, 1], [0]])
    assert out.moves["relocate"] == 1
    assert out.score_after == pytest.approx(120 - (2 + np.sqrt(2)) - 1)


def test_a_swap_exchanges_tasks_that_each_agent_reaches_cheaper() -> None:
    """Capacity 1 each: a0 holds the task next to a1 and a1 the one next to a0."""
    scn = hand([{"start": [0, 0], "capacity": 1}, {"start": [100, 0], "capacity": 1}], [(2, 0, 150.0), (98, 0, 150.0)])
    out = improve_paths(scn.problem, [[1], [0]])
    assert out.paths == [[0], [1]]
    assert out.moves["swap"] + out.moves["relocate"] + out.moves["tails"] >= 1
    assert out.score_after == pytest.approx(300 - 4)


def test_a_tail_exchange_merges_two_tours_from_one_depot() -> None:
    """Two agents at one depot, each with a tour out to one of two neighbouring tasks: one tour
    of both saves a return leg and an outbound leg."""
    depot = {"start": [0, 0], "end": [0, 0], "energy": 200.0}
    scn = hand([depot, depot], [(40, 0, 100.0), (40, 2, 100.0)])
    out = improve_paths(scn.problem, [[0], [1]])
    assert sorted(len(p) for p in out.paths) == [0, 2]
    assert out.score_after == pytest.approx(200 - 40 - 2 - np.hypot(40, 2))


def test_solve_skips_the_phase_on_an_allocation_that_was_not_agreed() -> None:
    scn = generate("uniform", 6, 30, seed=4)
    res = solve(scn, "cbba", "H1", network=SimConfig(max_rounds=1), improve=True)
    assert not res.converged
    assert "skipped" in res.metrics["improve"]


def test_improve_is_refused_for_other_algorithms() -> None:
    with pytest.raises(ValueError, match="^improve: only for cbba and ai-cbba"):
        solve(generate("uniform", 2, 3, seed=0), "greedy", "H1", improve=True)


@SETTINGS
@given(family=st.sampled_from(FAMILIES), n=st.integers(1, 5), m=st.integers(0, 20), seed=st.integers(0, 10_000))
def test_agents_exchanging_bids_reach_the_in_process_result(family: str, n: int, m: int, seed: int) -> None:
    """N PhaseAgents, each with only the agreed paths, exchange wire bids (in a shuffled order)
    round by round: every agent ends with the same paths, those of the in-process driver."""
    scn = generate(family, n, m, seed=seed)
    p = scn.problem
    paths = random_allocation(p, np.random.default_rng(seed))
    agents = [PhaseAgent(p, i, paths) for i in range(n)]
    rng = np.random.default_rng(seed + 1)
    for _ in range(200):
        msgs = [json.loads(json.dumps(a.bid())) for a in agents]  # through the wire
        for a in agents:
            for k in rng.permutation(n):
                if int(k) != a.index:
                    assert a.receive(msgs[k])
            assert a.ready()
            a.advance()
        assert all(a.paths == agents[0].paths for a in agents)
        if agents[0].done:
            break
    assert all(a.done for a in agents)
    ref = improve_paths(p, paths, incremental=False)
    assert agents[0].paths == ref.paths


def test_a_bid_that_claims_more_than_it_gains_is_refused() -> None:
    scn = hand([{"start": [0, 0], "end": [0, 0], "energy": 100.0}], [(10, 0, 15.0), (11, 0, 15.0), (12, 0, 15.0)])
    p = scn.problem
    agents = [PhaseAgent(p, 0, [[]])]
    move = from_wire(agents[0].bid()["bid"])
    assert move is not None and verify(p, agents[0].paths, move)
    inflated = Move(move.kind, move.agent, move.tasks, move.gain + 1.0, move.path)
    assert not verify(p, agents[0].paths, inflated)
    stolen = Move("insert", 0, (0,), 5.0, (0,), more=((0, ()),))  # the same agent twice
    assert not verify(p, agents[0].paths, stolen)


@SETTINGS
@given(family=st.sampled_from(FAMILIES), n=st.integers(2, 6), m=st.integers(1, 30), seed=st.integers(0, 10_000))
def test_checking_bids_only_when_the_resolution_reaches_them_accepts_the_same_bids(
    family: str, n: int, m: int, seed: int
) -> None:
    """Some agents' bids are forged (gain inflated, a task stolen from a third agent, an agent
    twice): resolving with ``verify`` asked lazily accepts exactly what dropping every refused bid
    first accepts, and no refused bid."""
    scn = generate(family, n, m, seed=seed)
    p = scn.problem
    rng = np.random.default_rng(seed)
    paths = random_allocation(p, rng)
    known = view(p, paths)
    bids = [propose(p, paths, i, known, 1e-6) for i in range(n)]
    for i in rng.permutation(n)[: rng.integers(1, n + 1)]:
        move = bids[i]
        how = rng.integers(3)
        if move is not None and how == 0:
            bids[i] = dataclasses.replace(move, gain=move.gain + float(rng.uniform(1, 500)))
        elif how == 1 and any(paths[k] for k in range(n) if k != i):
            k = int(rng.choice([k for k in range(n) if k != i and paths[k]]))
            bids[i] = Move("insert", i, (paths[k][0],), 1e6, tuple(paths[i]) + (paths[k][0],))
        elif how == 2:
            bids[i] = Move("insert", i, (), 1e6, tuple(paths[i]), more=((i, tuple(paths[i])),))

    def ok(move: Move) -> bool:
        return verify(p, paths, move, 1e-6)

    eager = resolve([b if b is not None and ok(b) else None for b in bids])
    lazy = resolve(bids, ok)
    assert lazy == eager and all(ok(b) for b in lazy)


def test_a_phase_agent_refuses_a_received_bid_that_claims_more_than_it_gains() -> None:
    """Two agents; a1's bid arrives with its gain inflated: a0 accepts nothing of it (its own bid,
    or none), where an honest copy of the same bid would have been accepted."""
    scn = hand(
        [{"start": [0, 0], "end": [0, 0], "energy": 100.0}, {"start": [50, 0], "end": [50, 0], "energy": 100.0}],
        [(10, 0, 15.0), (52, 0, 15.0)],
    )
    p = scn.problem
    honest, forged = PhaseAgent(p, 0, [[], []]), PhaseAgent(p, 0, [[], []])
    msg = PhaseAgent(p, 1, [[], []]).bid()
    assert msg["bid"] is not None
    inflated = json.loads(json.dumps(msg))
    inflated["bid"]["gain"] += 1.0
    for agent, m in ((honest, msg), (forged, inflated)):
        agent.bid()
        assert agent.receive(m) and agent.ready()
    took = {mv.agent for mv in honest.advance()}
    assert 1 in took and 1 not in {mv.agent for mv in forged.advance()}


@SETTINGS
@given(
    family=st.sampled_from(FAMILIES),
    n=st.integers(1, 6),
    m=st.integers(0, 40),
    seed=st.integers(0, 10_000),
    start=st.sampled_from(["random", "cbba"]),
)
def test_the_memo_of_bids_makes_the_same_rounds_as_recomputing_every_bid(
    family: str, n: int, m: int, seed: int, start: str
) -> None:
    """The in-process driver keeps an agent's last bid while nothing its bid reads changed
    (algorithms/memo.py): the very rounds, moves and paths of recomputing every bid."""
    scn = generate(family, n, m, seed=seed)
    p = scn.problem
    if start == "cbba":
        paths = [[scn.task_index[t] for t in scn_path] for scn_path in solve(scn, "cbba", "H1").assignment.values()]
    else:
        paths = random_allocation(p, np.random.default_rng(seed))
    memo = improve_paths(p, paths)
    every = improve_paths(p, paths, incremental=False)
    assert (memo.paths, memo.moves, memo.rounds) == (every.paths, every.moves, every.rounds)


def test_a_replacement_puts_the_new_task_where_it_fits_not_only_in_the_old_ones_place() -> None:
    """a0 (capacity 2, budget 22) holds t0 and t1 along the x axis; t2 (reward 100) lies behind
    its start. In t1's place the route is 25 long, over the budget; first in the route, 20."""
    scn = hand([{"start": [0, 0], "capacity": 2, "energy": 22.0}], [(10, 0, 50.0), (12, 0, 40.0), (-5, 0, 100.0)])
    out = improve_paths(scn.problem, [[0, 1]])
    assert out.paths == [[2, 0]]
    assert out.moves["replace"] == 1
    assert out.score_after == pytest.approx(150 - 20)


def test_a_swap_puts_each_task_where_it_costs_least_in_the_other_path() -> None:
    """Capacity 2 each. a0 (budget 18) holds t0 and t1, a1 holds t2 and t3; t1 is a1's way and
    t3 lies behind a0's start. In t1's place t3 makes a0's route 23 long, over its budget; first
    in the route, 16 (SWAP*); a1's route gets 17 shorter."""
    agents = [{"start": [0, 0], "capacity": 2, "energy": 18.0}, {"start": [20, 0], "capacity": 2, "energy": 40.0}]
    scn = hand(agents, [(10, 0, 40.0), (14, 0, 40.0), (25, 0, 40.0), (-3, 0, 40.0)])
    out = improve_paths(scn.problem, [[0, 1], [2, 3]])
    assert out.score_before == pytest.approx(160 - 14 - 33)
    assert out.paths == [[3, 0], [2, 1]]
    assert out.moves["swap"] == 1
    assert out.score_after == pytest.approx(160 - 16 - 16)


@SETTINGS
@given(family=st.sampled_from(FAMILIES), k=st.integers(0, 9), seed=st.integers(0, 10_000))
def test_a_chain_updates_its_detours_by_the_edge_it_splits_to_those_of_the_longer_path(
    family: str, k: int, seed: int
) -> None:
    p = generate(family, 2, 12, seed=seed).problem
    rng = np.random.default_rng(seed)
    order = [int(t) for t in rng.permutation(12)]
    path, j, at = order[:k], order[k], int(rng.integers(0, k + 1))
    longer = path[:at] + [j] + path[at:]
    assert np.array_equal(grown(p, 1, path, detours(p, 1, path), at, j), detours(p, 1, longer))


@pytest.mark.parametrize("symmetric", [True, False])
def test_detours_read_from_rows_equal_those_of_the_stop_legs(symmetric: bool) -> None:
    """The detours come from rows of the task distances (legs.stop_rows); on asymmetric distances
    (none that positions give) from their columns where a task is the destination."""
    p = generate("uniform", 2, 12, seed=3).problem
    if not symmetric:
        skew = np.random.default_rng(0).uniform(0, 1, p.dist_tt.shape)
        p = dataclasses.replace(p, dist_tt=p.dist_tt + skew * (1 - np.eye(12)))
    path = [4, 1, 7]
    s = np.array([-1, *path, -2])
    tasks = np.arange(12)[None, :]
    u, v = s[:-1, None], s[1:, None]
    by_legs = leg(p, 1, u, tasks) + leg(p, 1, tasks, v) - leg(p, 1, u, v)
    assert np.array_equal(detours(p, 1, path), by_legs)
    assert np.array_equal(grown(p, 1, path, detours(p, 1, path), 2, 9), detours(p, 1, [4, 1, 9, 7]))
