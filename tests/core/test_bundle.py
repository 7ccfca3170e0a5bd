"""Bundle building (CBBA phase I): best insertion, the four heuristics, warping and the DMG check."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.bundle import NONE, Planner, build_bundle
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.heuristics import EPS, HEURISTICS, bid_scores
from aicbba_daemon.core.scoring import path_length
from aicbba_daemon.core.validate import scenario_from_dict


def line_scenario(end=None, energy=None, capacity=None):
    """One agent at the origin; tasks on the x axis at 10, 20 and 40, rewards 30, 30, 100."""
    agent = {"id": "a", "start": [0, 0], "energy": energy, "capacity": capacity}
    if end is not None:
        agent["end"] = end
    tasks = [{"id": f"t{x}", "position": [x, 0], "reward": r} for x, r in ((10, 30), (20, 30), (40, 100))]
    return scenario_from_dict({"version": 1, "agents": [agent], "tasks": tasks})


def brute_best_insertion(problem, i, path, j):
    """Least extra length of inserting j anywhere into path, by trying every position."""
    base = path_length(problem, i, path)
    return min(path_length(problem, i, path[:n] + [j] + path[n:]) - base for n in range(len(path) + 1))


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(FAMILIES), st.integers(0, 10_000), st.data())
def test_detour_matrix_matches_brute_force(family, seed, data):
    """After any sequence of insertions the cached detours equal a brute-force recomputation."""
    scn = generate(family, 2, 8, seed)
    p = scn.problem
    planner = Planner(p, 0)
    order = data.draw(st.permutations(range(8)))[: data.draw(st.integers(0, 6))]
    for j in order:
        planner.insert(j, data.draw(st.integers(0, len(planner.path))))
    assert planner.length == pytest.approx(path_length(p, 0, planner.path))
    rows = planner.detour
    for j in set(range(8)) - set(planner.path):
        assert rows[:, j].min() == pytest.approx(brute_best_insertion(p, 0, list(planner.path), j), abs=1e-9)


def test_set_path_rebuilds_the_cache():
    """set_path to another path gives the same detours as inserting those tasks one by one."""
    p = generate("uniform", 1, 6, 3).problem
    a, b = Planner(p, 0), Planner(p, 0)
    for pos, j in enumerate([4, 1, 3]):
        a.insert(j, pos)
    b.set_path([4, 1, 3])
    np.testing.assert_allclose(a.detour, b.detour)
    assert a.length == pytest.approx(b.length)


def test_heuristics_by_definition():
    """H1..H4 are gamma-dE, gamma, gamma/dE and (gamma-dE)/E_rem."""
    g, de = np.array([30.0, 10.0]), np.array([10.0, 20.0])
    np.testing.assert_allclose(bid_scores("H1", g, de, 50.0), [20, -10])
    np.testing.assert_allclose(bid_scores("H2", g, de, 50.0), [30, 10])
    np.testing.assert_allclose(bid_scores("H3", g, de, 50.0), [3, 0.5])
    np.testing.assert_allclose(bid_scores("H4", g, de, 50.0), [0.4, -0.2])


def test_degenerate_cases():
    """dE = 0 divides H3 by EPS; unlimited energy makes H4 equal H1; E_rem = 0 divides by EPS."""
    g, de = np.array([30.0]), np.array([0.0])
    assert bid_scores("H3", g, de, 5.0)[0] == pytest.approx(30.0 / EPS)
    np.testing.assert_allclose(bid_scores("H4", g, np.array([4.0]), math.inf), [26.0])
    assert bid_scores("H4", g, de, 0.0)[0] == pytest.approx(30.0 / EPS)
    with pytest.raises(ValueError, match="heuristic"):
        bid_scores("H9", g, de, 1.0)


def empty_view(m):
    return np.zeros(m), np.full(m, NONE, dtype=np.int32)


def test_bundle_takes_best_marginal_tasks_in_path_order():
    """With H1 on the line, the agent takes t40 first (100 - 40), then t10 and t20 for free (on the way)."""
    scn = line_scenario()
    planner = Planner(scn.problem, 0)
    y, z = empty_view(3)
    bundle, bids = [], []
    build_bundle(planner, "H1", y, z, bundle, bids)
    assert bundle[0] == 2
    assert sorted(bundle) == [0, 1, 2]
    assert planner.path == [0, 1, 2]  # execution order along the line
    assert z.tolist() == [0, 0, 0]


def test_warped_bids_never_increase_along_the_bundle():
    """With H1 the raw score of t10 after t40 is 30 (free detour) > ... ; bids stay non-increasing (Lemma 4)."""
    for family in FAMILIES:
        for seed in range(5):
            p = generate(family, 1, 12, seed).problem
            for h in HEURISTICS:
                planner = Planner(p, 0)
                y, z = empty_view(12)
                bundle, bids = [], []
                build_bundle(planner, h, y, z, bundle, bids)
                assert all(a >= b for a, b in zip(bids, bids[1:])), (family, seed, h, bids)
                assert all(b > 0 for b in bids)


def test_dmg_check_flags_h1_on_the_line_and_not_h2():
    """Adding t40 makes t10's H1 detour drop from 20 to 0 (raw score rises): a DMG violation; H2 has none."""
    scn = line_scenario(end=[0, 0])
    stats = {}
    for h in ("H1", "H2"):
        y, z = empty_view(3)
        stats[h] = build_bundle(Planner(scn.problem, 0), h, y, z, [], [])
    assert stats["H1"].dmg_violations > 0
    assert stats["H1"].warped > 0
    assert stats["H2"].dmg_violations == 0


def test_budget_capacity_and_capability_limit_the_bundle():
    """Energy 45 (open path) reaches t40 only alone or t10+t20; capacity 1 stops at one task."""
    y, z = empty_view(3)
    bundle = []
    build_bundle(Planner(line_scenario(energy=45.0).problem, 0), "H1", y, z, bundle, [])
    assert path_length(line_scenario().problem, 0, sorted(bundle)) <= 45.0
    y, z = empty_view(3)
    bundle = []
    build_bundle(Planner(line_scenario(capacity=1).problem, 0), "H1", y, z, bundle, [])
    assert len(bundle) == 1
    y, z = empty_view(3)
    bundle = []
    build_bundle(Planner(line_scenario(capacity=0).problem, 0), "H2", y, z, bundle, [])
    assert bundle == []


def test_cannot_outbid_a_higher_bid():
    """A task held by another agent at a higher bid is not taken; at an equal bid the lower index wins."""
    scn = line_scenario()
    y, z = empty_view(3)
    y[:], z[:] = 1000.0, 1  # agent 1 holds everything at 1000
    bundle = []
    build_bundle(Planner(scn.problem, 0), "H1", y, z, bundle, [])
    assert bundle == []
    y, z = empty_view(3)
    y[:], z[:] = 30.0, 1  # H2 bid of t10/t20 equals 30: agent 0 < 1 wins the tie
    bundle = []
    build_bundle(Planner(scn.problem, 0), "H2", y, z, bundle, [])
    assert set(bundle) == {0, 1, 2}


# -- the pre-incremental Planner, kept as the reference the incremental one must equal ---------------
class ReferencePlanner:
    """The Planner before incremental scores: every query takes a min over the whole detour matrix."""

    def __init__(self, problem, i, allowed=None, fixed=0):
        assert fixed == 0  # the runs compared here have no fixed stops
        self.p, self.i = problem, i
        self.biddable = problem.eligible[i] if allowed is None else problem.eligible[i] & allowed
        self.cap = int(problem.capacity[i])
        self.path = []
        self.rows = [self._row(0)]
        self.length = float(problem.dist_se[i])
        self.open = self.biddable.copy()

    def _row(self, n):
        p, i, path = self.p, self.i, self.path
        from_prev = p.dist_st[i] if n == 0 else p.dist_tt[path[n - 1]]
        if n < len(path):
            nxt = path[n]
            return from_prev + p.dist_tt[nxt] - float(p.dist_st[i, nxt] if n == 0 else p.dist_tt[path[n - 1], nxt])
        if not p.has_end[i]:
            return from_prev + np.zeros(p.n_tasks) - 0.0
        return from_prev + p.dist_te[i] - float(p.dist_se[i] if n == 0 else p.dist_te[i, path[n - 1]])

    def set_path(self, path):
        if path != self.path:
            self.path = list(path)
            self.rows = [self._row(n) for n in range(len(path) + 1)]
            self.length = path_length(self.p, self.i, self.path)
            self.open = self.biddable.copy()
            self.open[self.path] = False

    def insert(self, j, pos):
        self.length += float(self.rows[pos][j])
        self.path.insert(pos, j)
        self.open[j] = False
        self.rows[pos : pos + 1] = [self._row(pos), self._row(pos + 1)]

    def best_position(self, j):
        return int(np.array(self.rows)[:, j].argmin())

    def raw_scores(self, heuristic):
        p, i = self.p, self.i
        d_energy = np.array(self.rows).min(axis=0) * p.epd[i]
        feasible = self.open & (len(self.path) < self.cap)
        if np.isfinite(p.energy[i]):
            feasible = feasible & (d_energy <= p.energy[i] - p.epd[i] * self.length)
        e_rem = float(p.energy[i] - p.epd[i] * self.length)
        return bid_scores(heuristic, p.reward, d_energy, e_rem) * feasible


def _seeded(family, seed):
    """A seeded scenario of 1-8 agents and 0-40 tasks; every third one unbudgeted with capacities 3-8."""
    rng = np.random.default_rng([seed, 5])
    n, m = int(rng.integers(1, 9)), int(rng.integers(0, 41))
    doc = generate(family, n, m, seed).to_json()
    if seed % 3 == 2:
        for a in doc["agents"]:
            a.update(energy=None, end=None, capacity=int(rng.integers(3, 9)))
    return scenario_from_dict(doc)


@pytest.mark.parametrize("family", FAMILIES)
def test_incremental_bundles_equal_the_reference_on_seeded_scenarios(family):
    """On 250 seeded scenarios per family, with random rival bids and random base paths, the
    incremental planner builds the very bundles, bids, paths, DMG counts and detours of the
    full-min reference (exact equality)."""
    for seed in range(250):
        p = _seeded(family, seed).problem
        rng = np.random.default_rng(seed)
        h = HEURISTICS[seed % 4]
        i = int(rng.integers(p.n_agents))
        y0 = np.where(rng.random(p.n_tasks) < 0.3, rng.uniform(0, 60, p.n_tasks), 0.0)
        z0 = np.where(y0 > 0, rng.integers(0, p.n_agents, p.n_tasks), NONE).astype(np.int32)
        base = [int(j) for j in rng.permutation(p.n_tasks)[: int(rng.integers(0, 3))]]
        out = []
        for planner in (Planner(p, i), ReferencePlanner(p, i)):
            planner.set_path(base)
            y, z, bundle, bids = y0.copy(), z0.copy(), [], []
            stats = build_bundle(planner, h, y, z, bundle, bids)
            out.append((bundle, bids, list(planner.path), y.tolist(), z.tolist(), stats, planner.length))
        assert out[0] == out[1], (family, seed, h)


@pytest.mark.parametrize("family", FAMILIES)
def test_cbba_runs_equal_the_reference_planner(family, monkeypatch):
    """Whole CBBA runs (every heuristic, also over a lossy line) give identical final states with the
    incremental planner and with the reference planner swapped into the engine."""
    from aicbba_daemon.core import cbba
    from aicbba_daemon.sim.simulator import SimConfig, simulate

    for seed in range(12):
        p = _seeded(family, 1000 + seed).problem
        h = HEURISTICS[seed % 4]
        config = SimConfig(topology="line", drop=0.2, delay=1, seed=seed) if seed % 3 == 0 else SimConfig()
        runs = []
        for planner in (Planner, ReferencePlanner):
            monkeypatch.setattr(cbba, "Planner", planner)
            out = simulate(p, h, config)
            runs.append(
                (
                    out.paths,
                    out.rounds,
                    out.dmg_violations,
                    out.warped,
                    [(s.y.tolist(), s.z.tolist(), s.bundle) for s in out.states],
                )
            )
        assert runs[0] == runs[1], (family, seed, h)


def test_fixed_stops_stay_first_in_the_path():
    """A planner with fixed stops (a task its robot executes) never inserts before them, and its
    best detours are the minimum over the later positions only, through inserts too."""
    scn = generate("uniform", 2, 12, seed=5)
    p = scn.problem
    free, fixed = Planner(p, 0), Planner(p, 0, fixed=1)
    far = int(np.argmax(p.dist_st[0]))
    for pl in (free, fixed):
        pl.set_path([far])
    others = [j for j in range(p.n_tasks) if j != far]
    assert any(free.best_position(j) == 0 for j in others)  # without the fixed stop some would go first
    assert all(fixed.best_position(j) >= 1 for j in others)
    for j in others[:4]:
        fixed.insert(j, fixed.best_position(j))
        assert fixed.path[0] == far
        rows = fixed.detour
        open_ = [t for t in range(p.n_tasks) if fixed.open[t]]
        assert np.allclose(fixed.best_d[open_], rows[1:, open_].min(axis=0))
