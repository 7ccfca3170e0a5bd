"""Tests of the seeded scenario generator (aicbba_daemon.core.generate)."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aicbba_daemon.core.generate import FAMILIES, default_scenario_path, generate
from aicbba_daemon.core.validate import load_scenario, loads_scenario, scenario_from_dict

REQUIRED = {"uniform", "clustered", "depot", "tight", "loose", "hetero"}


def test_families_listed():
    """FAMILIES names at least every family the contract's users rely on."""
    assert REQUIRED <= set(FAMILIES)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("family", FAMILIES)
def test_round_trip_through_json(family, dim):
    """Every family validates and survives dumps -> loads unchanged, with ids, meta and name as specified."""
    scn = generate(family, 3, 8, seed=11, dim=dim)
    again = loads_scenario(scn.dumps())
    assert again == scn
    assert scenario_from_dict(json.loads(scn.dumps())) == scn
    assert scn.agent_ids == ("a0", "a1", "a2")
    assert scn.task_ids == tuple(f"t{j}" for j in range(8))
    assert scn.meta == {"family": family, "seed": 11}
    assert scn.name == f"{family}-3x8-s11"
    assert scn.dim == dim
    assert all(len(t.position) == dim for t in scn.tasks)


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_identical_different_seed_differs(family):
    """The same arguments give a byte-identical scenario; another seed gives another scenario."""
    a = generate(family, 4, 10, seed=7)
    b = generate(family, 4, 10, seed=7)
    c = generate(family, 4, 10, seed=8)
    assert a.dumps() == b.dumps()
    assert c.tasks != a.tasks


def test_global_random_state_untouched():
    """generate draws from its own Generator: neither numpy's nor the stdlib's global state moves."""
    np.random.seed(3)
    random.seed(3)
    np_before, py_before = np.random.get_state()[1].copy(), random.getstate()
    for family in FAMILIES:
        generate(family, 3, 6, seed=1)
    assert (np.random.get_state()[1] == np_before).all()
    assert random.getstate() == py_before


def test_depot_shares_start_and_end():
    """In the depot family every agent starts and ends at one and the same base."""
    scn = generate("depot", 5, 10, seed=2)
    base = scn.agents[0].start
    assert all(a.start == base and a.end == base for a in scn.agents)


def test_loose_has_no_limits():
    """The loose family has no energy limit (null in JSON) and no capacity limit."""
    scn = generate("loose", 4, 10, seed=2)
    assert all(math.isinf(a.energy) and a.capacity is None for a in scn.agents)
    assert all(doc["energy"] is None for doc in json.loads(scn.dumps())["agents"])


def test_tight_budgets_small():
    """Tight budgets are small next to the 100x100 square: energy <= 55, capacity <= 3."""
    scn = generate("tight", 6, 20, seed=4)
    assert all(0 < a.energy <= 55 and 1 <= a.capacity <= 3 for a in scn.agents)
    p = scn.problem
    reachable = (p.epd[:, None] * p.dist_st <= p.energy[:, None]).sum(axis=1)
    assert reachable.mean() < 0.5 * scn.n_tasks  # most tasks are out of reach of a given agent


def test_hetero_has_capabilities():
    """Hetero agents have capabilities, some tasks need one only some agents have, efficiencies differ."""
    scn = generate("hetero", 4, 20, seed=5)
    assert all(a.capabilities for a in scn.agents)
    assert any(t.requires for t in scn.tasks)
    elig = scn.problem.eligible
    assert not elig.all()  # some (agent, task) pair is ruled out by capability
    assert elig.any(axis=0).all()  # ... yet every task has someone able to do it
    assert len({a.energy_per_distance for a in scn.agents}) > 1
    assert len({a.energy for a in scn.agents}) > 1


def test_clustered_tasks_are_clustered():
    """Clustered tasks lie closer to their nearest neighbour than uniform tasks do."""

    def nn(scn):
        d = scn.problem.dist_tt + np.eye(scn.n_tasks) * 1e9
        return d.min(axis=1).mean()

    clustered = np.mean([nn(generate("clustered", 2, 30, seed=s)) for s in range(5)])
    uniform = np.mean([nn(generate("uniform", 2, 30, seed=s)) for s in range(5)])
    assert clustered < 0.8 * uniform


def test_problem_non_trivial():
    """Some tasks are not worth doing alone for some agents (reward below the energy to reach them)."""
    for family in FAMILIES:
        p = generate(family, 4, 12, seed=1).problem
        assert (p.reward[None, :] < p.epd[:, None] * p.dist_st).any(), family


@pytest.mark.parametrize(
    "args, word",
    [
        (("warehouse", 2, 3, 0), "family"),
        (("uniform", -1, 3, 0), "n_agents"),
        (("uniform", 0, 3, 0), "n_agents"),
        (("uniform", 2, -3, 0), "n_tasks"),
        (("uniform", 2, 3, -1), "seed"),
    ],
)
def test_bad_arguments_raise_one_line(args, word):
    """Unknown families and negative counts raise ValueError with a one-line message naming the problem."""
    with pytest.raises(ValueError) as info:
        generate(*args)
    assert word in str(info.value) and "\n" not in str(info.value)


def test_bad_dim_raises():
    """Only 2-D and 3-D scenarios exist."""
    with pytest.raises(ValueError, match="dim"):
        generate("uniform", 2, 3, 0, dim=4)


def test_zero_tasks_and_custom_name():
    """A scenario without tasks is valid, and an explicit name is used as given."""
    scn = generate("uniform", 2, 0, seed=0, name="empty")
    assert scn.n_tasks == 0 and scn.name == "empty"
    assert loads_scenario(scn.dumps()) == scn


def test_default_scenario_bundled():
    """The bundled default.json loads and is generate('uniform', 4, 12, seed=1) named 'default'."""
    path = default_scenario_path()
    assert path.is_file()
    scn = load_scenario(path)
    assert scn == generate("uniform", 4, 12, seed=1, name="default")
    assert scn.name == "default"


def test_generate_is_pure_core():
    """Importing the generator pulls in no scipy (the core is numpy + stdlib only)."""
    code = "import sys, aicbba_daemon.core.generate; print('scipy' in sys.modules)"
    root = Path(generate.__code__.co_filename).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    assert out.stdout.strip() == "False"
