"""Tests of the problem model (validation, defaults, meta, round trip) and of contract scoring
on a hand-checkable fixture (aicbba_daemon.core.model, aicbba_daemon.core.scoring)."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.model import MAX_COORDINATE, MAX_REWARD
from aicbba_daemon.core.scoring import evaluate, path_length, path_problems, path_score
from aicbba_daemon.core.validate import load_scenario, loads_scenario, scenario_from_dict, scenario_warnings


def base() -> dict[str, Any]:
    """A valid two-agent, two-task scenario document that each malformed case breaks once."""
    return {
        "version": 1,
        "name": "base",
        "agents": [{"id": "a0", "start": [0, 0], "energy": 100.0}, {"id": "a1", "start": [5, 5], "end": [5, 5]}],
        "tasks": [
            {"id": "t0", "position": [1, 2], "reward": 10.0},
            {"id": "t1", "position": [3, 4], "reward": 20.0, "requires": "survey"},
        ],
    }


def edit(fn) -> str:
    """JSON text of ``base()`` after ``fn`` mutated it (NaN/Infinity floats become JSON tokens)."""
    doc = base()
    fn(doc)
    return json.dumps(doc)


def _at(path: str, act: Callable[[Any, Any], None]):
    """A mutation applying ``act(parent, last_key)`` at ``"k1.k2..."`` (ints index lists)."""
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]

    def fn(doc: dict) -> None:
        obj = doc
        for k in keys[:-1]:
            obj = obj[k]
        act(obj, keys[-1])

    return fn


def _set(path: str, value: Any):
    """A mutation setting ``doc[k1][k2]... = value``."""
    return _at(path, lambda obj, k: obj.__setitem__(k, value))


def _del(path: str):
    return _at(path, lambda obj, k: obj.__delitem__(k))


def _rename(path: str, new: str):
    return _at(path, lambda obj, k: obj.__setitem__(new, obj.pop(k)))


MALFORMED: list[tuple[str, str, str, str]] = [
    # (case, JSON text, field the error must name, text the message must contain)
    ("duplicate agent id", edit(_set("agents.1.id", "a0")), "agents[1].id", "duplicate id 'a0'"),
    ("duplicate task id", edit(_set("tasks.1.id", "t0")), "tasks[1].id", "duplicate id 't0'"),
    ("NaN in a position", edit(_set("tasks.0.position", [1, float("nan")])), "tasks[0].position[1]", "finite"),
    (
        "NaN token, raw",
        '{"version": 1, "agents": [{"id": "a", "start": [NaN, 0]}], "tasks": []}',
        "agents[0].start[0]",
        "finite",
    ),
    ("Infinity energy", edit(_set("agents.0.energy", float("inf"))), "agents[0].energy", "finite"),
    ("-Infinity reward", edit(_set("tasks.0.reward", float("-inf"))), "tasks[0].reward", "finite"),
    ("NaN end", edit(_set("agents.1.end", [float("nan"), 5])), "agents[1].end[0]", "finite"),
    ("negative reward", edit(_set("tasks.1.reward", -1)), "tasks[1].reward", ">= 0"),
    ("negative energy", edit(_set("agents.0.energy", -0.5)), "agents[0].energy", ">= 0"),
    (
        "negative energy_per_distance",
        edit(_set("agents.0.energy_per_distance", -1)),
        "agents[0].energy_per_distance",
        "> 0",
    ),
    # issue 11: content that validated but should not
    ("zero energy_per_distance", edit(_set("agents.0.energy_per_distance", 0)), "agents[0].energy_per_distance", "> 0"),
    ("task id equal to an agent id", edit(_set("tasks.1.id", "a1")), "tasks[1].id", "also an agent id"),
    ("empty name", edit(_set("name", "")), "name", "non-empty"),
    ("blank name", edit(_set("name", "  ")), "name", "non-empty"),
    ("huge position", edit(_set("agents.0.start", [1e300, 0])), "agents[0].start[0]", "at most"),
    ("huge reward", edit(_set("tasks.0.reward", 1e308)), "tasks[0].reward", "at most"),
    ("huge energy", edit(_set("agents.0.energy", 1e300)), "agents[0].energy", "at most"),
    ("mixed 2-D/3-D task", edit(_set("tasks.1.position", [3, 4, 5])), "tasks[1].position", "mixed 2-D/3-D"),
    ("mixed 2-D/3-D end", edit(_set("agents.1.end", [5, 5, 0])), "agents[1].end", "mixed 2-D/3-D"),
    ("mixed 2-D/3-D start", edit(_set("agents.1.start", [5, 5, 0])), "agents[1].start", "mixed 2-D/3-D"),
    ("1-D point", edit(_set("tasks.0.position", [1])), "tasks[0].position", "2 or 3"),
    ("unknown version", edit(_set("version", 2)), "version", "unknown version 2"),
    ("string version", edit(_set("version", "1")), "version", "unknown version"),
    ("boolean version", edit(_set("version", True)), "version", "unknown version"),
    ("missing version", edit(_del("version")), "version", "missing"),
    ("unknown agent field", edit(_rename("agents.0.energy", "enrgy")), "agents[0].enrgy", "did you mean 'energy'"),
    ("unknown task field", edit(_rename("tasks.0.reward", "rewrd")), "tasks[0].rewrd", "did you mean 'reward'"),
    ("unknown top-level field", edit(_rename("agents", "agent")), "agent", "did you mean 'agents'"),
    ("string position", edit(_set("tasks.0.position", "1,2")), "tasks[0].position", "list of 2 or 3 numbers"),
    ("string coordinate", edit(_set("agents.0.start", [0, "0"])), "agents[0].start[1]", "number"),
    ("boolean reward", edit(_set("tasks.0.reward", True)), "tasks[0].reward", "number"),
    ("boolean energy", edit(_set("agents.0.energy", False)), "agents[0].energy", "number"),
    ("string energy", edit(_set("agents.0.energy", "100")), "agents[0].energy", "number"),
    ("boolean capacity", edit(_set("agents.0.capacity", True)), "agents[0].capacity", "integer"),
    ("negative capacity", edit(_set("agents.0.capacity", -1)), "agents[0].capacity", "integer"),
    ("fractional capacity", edit(_set("agents.0.capacity", 2.5)), "agents[0].capacity", "integer"),
    ("capabilities not a list", edit(_set("agents.0.capabilities", "survey")), "agents[0].capabilities", "list"),
    ("requires not a string", edit(_set("tasks.1.requires", ["survey"])), "tasks[1].requires", "string"),
    ("numeric id", edit(_set("agents.0.id", 7)), "agents[0].id", "string"),
    ("empty id", edit(_set("tasks.0.id", "")), "tasks[0].id", "non-empty"),
    ("name not a string", edit(_set("name", 3)), "name", "string"),
    ("missing agent id", edit(_del("agents.0.id")), "agents[0].id", "missing"),
    ("missing start", edit(_del("agents.1.start")), "agents[1].start", "missing"),
    ("missing task id", edit(_del("tasks.1.id")), "tasks[1].id", "missing"),
    ("missing position", edit(_del("tasks.0.position")), "tasks[0].position", "missing"),
    ("missing reward", edit(_del("tasks.1.reward")), "tasks[1].reward", "missing"),
    ("missing agents", edit(_del("agents")), "agents", "list"),
    ("missing tasks", edit(_del("tasks")), "tasks", "list"),
    ("no agents", edit(_set("agents", [])), "agents", "at least one"),
    ("agent not an object", edit(_set("agents.0", ["a0"])), "agents[0]", "object"),
    ("not an object", "[1, 2]", "scenario", "object"),
    ("invalid JSON", '{"version": 1,', "scenario", "invalid JSON"),
]


@pytest.mark.parametrize("case, text, field, needle", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_scenario_names_the_field_in_one_line(case: str, text: str, field: str, needle: str) -> None:
    """Each malformed document raises ScenarioError whose ``field`` is the offending field, whose
    message is one line ``"<field>: <problem>"`` and says what is wrong."""
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text)
    err = info.value
    assert err.field == field
    assert "\n" not in str(err)
    assert str(err).startswith(f"{field}: ")
    assert needle in str(err)


def test_huge_integer_literal_is_a_scenario_error() -> None:
    """A number too large to be a float (energy 1e400 written as a 401-digit integer) is rejected
    like Infinity: a one-line ScenarioError naming the field, not an OverflowError."""
    with pytest.raises(ScenarioError) as info:
        loads_scenario(edit(_set("agents.0.energy", 10**400)))
    assert info.value.field == "agents[0].energy"
    assert "finite" in str(info.value) and "\n" not in str(info.value)


def test_integer_literal_over_the_digit_limit_is_a_scenario_error() -> None:
    """A 5001-digit integer reward, which ``json.loads`` cannot even convert, is still reported as
    a ScenarioError (one line) rather than escaping as a bare ValueError."""
    text = edit(_set("tasks.0.reward", 0)).replace('"reward": 0', '"reward": 1' + "0" * 5000)
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text)
    assert "\n" not in str(info.value)


def test_valid_base_document_loads() -> None:
    """The base document every malformed case starts from is itself valid (so each case fails for
    its own reason only)."""
    scn = loads_scenario(json.dumps(base()))
    assert scn.agent_ids == ("a0", "a1") and scn.task_ids == ("t0", "t1")


# --------------------------------------------------------------------------- defaults, meta, round trip


def test_defaults_per_contract() -> None:
    """Absent/null optional fields take the contract's defaults: no end = open path, energy
    absent or null = unlimited, energy_per_distance 1.0, capacity absent or null = unlimited,
    capabilities absent = every task, requires null = anyone; the arrays follow."""
    scn = scenario_from_dict(
        {
            "version": 1,
            "agents": [
                {"id": "a", "start": [0, 0]},
                {"id": "b", "start": [1, 1], "energy": None, "capacity": None, "end": None},
                {"id": "c", "start": [2, 2], "capabilities": ["lift"], "capacity": 1, "energy": 5},
            ],
            "tasks": [
                {"id": "t", "position": [3, 3], "reward": 1},
                {"id": "u", "position": [4, 4], "reward": 2, "requires": None},
                {"id": "v", "position": [5, 5], "reward": 3, "requires": "survey"},
            ],
        }
    )
    a, b, c = scn.agents
    for ag in (a, b):
        assert ag.end is None and math.isinf(ag.energy) and ag.energy_per_distance == 1.0
        assert ag.capacity is None and ag.capabilities is None
        assert all(ag.can_do(t) for t in scn.tasks)
    assert scn.tasks[0].requires is None and scn.tasks[1].requires is None
    assert c.can_do(scn.tasks[0]) and c.can_do(scn.tasks[1]) and not c.can_do(scn.tasks[2])
    p = scn.problem
    assert list(p.capacity) == [3, 3, 1]
    assert math.isinf(p.energy[0]) and math.isinf(p.energy[1]) and p.energy[2] == 5
    assert list(p.epd) == [1.0, 1.0, 1.0]
    assert not p.has_end.any() and list(p.dist_se) == [0, 0, 0]
    assert scn.name == "scenario" and scn.dim == 2
    js = scn.to_json()["agents"][0]
    assert js["energy"] is None and js["capacity"] is None and "end" not in js


def test_meta_is_carried_untouched() -> None:
    """A ``meta`` value (any JSON) on the scenario, an agent or a task comes back unchanged from
    ``to_json`` and survives a dump/load round trip."""
    meta_s = {"author": "me", "nested": {"list": [1, 2.5, None, True, "x"]}}
    meta_a = [1, {"k": "v"}]
    meta_t = "just a string"
    doc = base()
    doc["meta"] = copy.deepcopy(meta_s)
    doc["agents"][1]["meta"] = copy.deepcopy(meta_a)
    doc["tasks"][0]["meta"] = meta_t
    scn = loads_scenario(json.dumps(doc))
    out = scn.to_json()
    assert out["meta"] == meta_s
    assert out["agents"][1]["meta"] == meta_a and "meta" not in out["agents"][0]
    assert out["tasks"][0]["meta"] == meta_t
    again = loads_scenario(scn.dumps())
    assert again.meta == meta_s and again.agents[1].meta == meta_a and again.tasks[0].meta == meta_t


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip_is_equal(family: str, dim: int) -> None:
    """``loads_scenario(scn.dumps())`` equals ``scn`` for every family (ends, capacities,
    capabilities, efficiencies, unlimited energy, meta), and dumping again gives the same text."""
    scn = generate(family, 4, 7, 13, dim=dim)
    back = loads_scenario(scn.dumps())
    assert back == scn
    assert back.dumps() == scn.dumps()
    assert back.problem.dist_tt.tolist() == scn.problem.dist_tt.tolist()


def test_round_trip_of_hand_document_with_every_field() -> None:
    """A document using every optional field round-trips to an equal scenario."""
    scn = fixture()
    assert loads_scenario(scn.dumps()) == scn


# --------------------------------------------------------------------------- scoring by hand


def fixture(r0_end: list[float] | None = None, r1_energy: float = 12.0, r2_energy: float = 5.0):
    """3 robots, 4 tasks, with 3-4-5 triangles so every length is checkable by hand.

    - r0: start (0,0), open path, unlimited energy, epd 1, capacity 2, can "survey".
      Path [t0, t1]: (0,0)->(3,4) = 5, (3,4)->(3,0) = 4, so D = 9, score 20+10-9 = 21.
      Path [t1, t0]: 3 + 4 = 7 (order matters on an open path).
      With end (0,0): [t0, t1] = 9 + 3 = 12, [t1, t0] = 7 + 5 = 12.
    - r1: start = end = (10,0), energy 12, epd 2, can "lift".
      Path [t2]: (10,0)->(10,3)->(10,0) = 6, energy 12 (exactly the budget), score 30-12 = 18.
    - r2: start (0,10), end (6,18), energy 5, epd 0.5. Empty path: D = |(6,8)| = 10, energy 5
      (exactly the budget), score -5.
    - t3 at (50,50), reward 100, left unassigned: earns nothing.

    Allocation [[t0,t1],[t2],[]]: score 21+18-5 = 34, total distance 9+6+10 = 25, average 25/3.
    """
    r0 = {"id": "r0", "start": [0, 0], "capacity": 2, "capabilities": ["survey"], "meta": {"colour": "red"}}
    if r0_end is not None:
        r0["end"] = r0_end
    return scenario_from_dict(
        {
            "version": 1,
            "name": "hand",
            "meta": {"note": "hand-checkable"},
            "agents": [
                r0,
                {
                    "id": "r1",
                    "start": [10, 0],
                    "end": [10, 0],
                    "energy": r1_energy,
                    "energy_per_distance": 2.0,
                    "capabilities": ["lift"],
                },
                {"id": "r2", "start": [0, 10], "end": [6, 18], "energy": r2_energy, "energy_per_distance": 0.5},
            ],
            "tasks": [
                {"id": "t0", "position": [3, 4], "reward": 20.0},
                {"id": "t1", "position": [3, 0], "reward": 10.0, "requires": None},
                {"id": "t2", "position": [10, 3], "reward": 30.0, "requires": "lift"},
                {"id": "t3", "position": [50, 50], "reward": 100.0, "meta": {"hard": True}},
            ],
        }
    )


def test_path_length_open_and_with_end() -> None:
    """Path lengths of the fixture by hand: open [t0,t1] = 9 and [t1,t0] = 7; with end (0,0) both
    are 12; r1's round trip to t2 is 6; an empty path costs start->end (10 for r2, 0 when open)."""
    p = fixture().problem
    assert path_length(p, 0, [0, 1]) == pytest.approx(9.0)
    assert path_length(p, 0, [1, 0]) == pytest.approx(7.0)
    assert path_length(p, 0, []) == 0.0
    assert path_length(p, 1, [2]) == pytest.approx(6.0)
    assert path_length(p, 1, []) == 0.0
    assert path_length(p, 2, []) == pytest.approx(10.0)
    closed = fixture(r0_end=[0, 0]).problem
    assert path_length(closed, 0, [0, 1]) == pytest.approx(12.0)
    assert path_length(closed, 0, [1, 0]) == pytest.approx(12.0)
    assert path_length(closed, 0, [1]) == pytest.approx(6.0)


def test_path_score_by_hand() -> None:
    """Theta = rewards - epd * D: r0 [t0,t1] = 21, r1 [t2] = 30 - 2*6 = 18, r2 [] = -0.5*10 = -5."""
    p = fixture().problem
    assert path_score(p, 0, [0, 1]) == pytest.approx(21.0)
    assert path_score(p, 0, [1, 0]) == pytest.approx(23.0)
    assert path_score(p, 1, [2]) == pytest.approx(18.0)
    assert path_score(p, 2, []) == pytest.approx(-5.0)


def test_evaluate_by_hand() -> None:
    """The fixture's allocation scores 34 with total distance 25, average 25/3 over all three
    robots (the idle one included), 3 tasks, no conflicts, feasible (budgets met exactly)."""
    ev = evaluate(fixture().problem, [[0, 1], [2], []])
    assert ev.score == pytest.approx(34.0)
    assert ev.total_distance == pytest.approx(25.0)
    assert ev.average_distance == pytest.approx(25.0 / 3)
    assert ev.tasks_assigned == 3 and ev.conflicts == 0
    assert ev.feasible and ev.problems == []
    closed = evaluate(fixture(r0_end=[0, 0]).problem, [[0, 1], [2], []])
    assert closed.score == pytest.approx(31.0) and closed.total_distance == pytest.approx(28.0)


def test_evaluate_flags_infeasible_paths_and_conflicts() -> None:
    """Breaking the capacity (3 tasks for r0), a capability (r0 lacks "lift"), the budget (r1 with
    11.9 energy, or r2 whose empty path alone needs 5 > 4.9) or exclusivity (t0 twice) is reported."""
    p = fixture().problem
    assert any("capacity" in s for s in path_problems(p, 0, [0, 1, 3]))
    assert any("capability" in s for s in path_problems(p, 0, [2]))
    assert path_problems(p, 1, [2]) == []
    assert any("energy" in s for s in path_problems(fixture(r1_energy=11.9).problem, 1, [2]))
    # loading now rejects such a budget; the scorer must still flag it on a problem built directly
    prob = fixture().problem
    prob = dataclasses.replace(prob, energy=np.where(np.arange(3) == 2, 4.9, prob.energy))
    ev = evaluate(prob, [[], [], []])
    assert not ev.feasible and ev.score == pytest.approx(-5.0) and ev.total_distance == pytest.approx(10.0)
    clash = evaluate(p, [[0], [], [0]])
    assert clash.conflicts == 1 and not clash.feasible and clash.tasks_assigned == 1


def test_duplicate_json_keys_are_rejected() -> None:
    """Two "energy" keys in one agent object are an error naming the key, not a silent last-wins."""
    text = json.dumps(base()).replace('"id": "a0",', '"id": "a0", "energy": 5, "energy": 500,', 1)
    assert text.count('"energy"') >= 2
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text)
    assert info.value.field == "energy"


def test_budget_below_the_start_to_end_leg_is_rejected() -> None:
    """An agent that cannot even afford start -> end has no feasible plan: rejected naming its energy."""
    doc = base()
    doc["agents"][0].update(start=[0, 0], end=[30, 40], energy=49.0, energy_per_distance=1.0)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert info.value.field == "agents[0].energy"
    doc["agents"][0]["energy"] = 50.0
    scenario_from_dict(doc)


def test_byte_order_mark_is_accepted(tmp_path) -> None:
    """A file saved with a UTF-8 byte-order mark loads like one without."""
    f = tmp_path / "bom.json"
    f.write_bytes(b"\xef\xbb\xbf" + json.dumps(base()).encode())
    assert load_scenario(f).n_agents == len(base()["agents"])


def test_a_task_no_agent_can_do_is_legal_but_named_in_a_warning() -> None:
    """A task requiring a capability no agent has validates, and the warning names the task and the
    capability; a capability some agent has (or an agent without a capability list) gives none."""
    doc = base()
    doc["agents"][0]["capabilities"] = ["lift"]
    doc["agents"][1]["capabilities"] = ["lift"]
    (warning,) = scenario_warnings(scenario_from_dict(doc))
    assert "t1" in warning and "'survey'" in warning and "t0" not in warning
    doc["agents"][1]["capabilities"] = ["survey"]
    assert scenario_warnings(scenario_from_dict(doc)) == []
    del doc["agents"][1]["capabilities"]
    assert scenario_warnings(scenario_from_dict(doc)) == []


def test_the_bounds_keep_every_derived_figure_finite() -> None:
    """At the largest accepted coordinates and rewards, distances and the score stay finite."""
    doc = base()
    doc["agents"][0].update(start=[-MAX_COORDINATE, -MAX_COORDINATE], energy=None)
    doc["tasks"][0].update(position=[MAX_COORDINATE, MAX_COORDINATE], reward=MAX_REWARD)
    scn = scenario_from_dict(doc)
    ev = evaluate(scn.problem, [[0, 1], []])
    assert math.isfinite(ev.score) and math.isfinite(ev.total_distance)
    assert np.isfinite(scn.problem.dist_tt).all()


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_CAPS = st.sampled_from(["cam", "arm", "lift"])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.none() | st.frozensets(_CAPS), min_size=0, max_size=5),
    st.lists(st.none() | _CAPS, min_size=0, max_size=8),
)
def test_eligibility_matrix_equals_can_do_on_every_pair(capabilities, requires):
    """build_problem's eligibility (one block per requirement) is Agent.can_do of each pair."""
    from aicbba_daemon.core.model import Agent, Scenario, Task, build_problem

    agents = tuple(Agent(f"a{i}", (0.0, 0.0), capabilities=c) for i, c in enumerate(capabilities))
    tasks = tuple(Task(f"t{j}", (1.0, float(j)), 1.0, requires=r) for j, r in enumerate(requires))
    scn = Scenario(name="caps", agents=agents, tasks=tasks)
    expect = np.array([[a.can_do(t) for t in tasks] for a in agents], dtype=bool).reshape(len(agents), len(tasks))
    np.testing.assert_array_equal(build_problem(scn).eligible, expect)
