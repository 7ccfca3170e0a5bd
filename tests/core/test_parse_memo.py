"""A daemon parses each mission's scenario with a memo of the last one (``core/validate.py``,
``ParseMemo``): a live mission's child repeats its parent's items. The memo changes no result
and no refusal: equal items are reused, changed ones checked afresh, ids still checked unique."""

from __future__ import annotations

import copy

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.core.errors import ScenarioError
from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.core.validate import ParseMemo, scenario_from_dict


def _doc(family: str = "uniform", seed: int = 1) -> dict:
    return generate(family, 4, 12, seed=seed).to_json()


@settings(max_examples=40, deadline=None)
@given(family=st.sampled_from(FAMILIES), seed=st.integers(0, 1000), cut=st.integers(0, 11), moved=st.integers(0, 11))
def test_with_the_memo_a_child_parses_to_what_it_parses_to_alone(family: str, seed: int, cut: int, moved: int) -> None:
    parent = _doc(family, seed)
    memo = ParseMemo()
    assert scenario_from_dict(parent, memo) == scenario_from_dict(parent)
    child = copy.deepcopy(parent)
    del child["tasks"][cut]  # a cancel shifts every task after it
    child["tasks"].append({"id": "new", "position": [1.0, 2.0], "reward": 5.0})
    k = moved % len(child["tasks"])
    child["tasks"][k] = {**child["tasks"][k], "reward": child["tasks"][k]["reward"] + 1.0}
    mine = scenario_from_dict(child, memo)
    assert mine == scenario_from_dict(child)
    assert mine.tasks[k].reward == child["tasks"][k]["reward"]


def test_an_item_reused_from_the_memo_still_has_its_id_checked_unique() -> None:
    doc = _doc()
    memo = ParseMemo()
    scenario_from_dict(doc, memo)
    twice = copy.deepcopy(doc)
    twice["tasks"].append(copy.deepcopy(doc["tasks"][0]))
    with pytest.raises(ScenarioError, match=r"^tasks\[12\]\.id: duplicate id"):
        scenario_from_dict(twice, memo)
    agents = copy.deepcopy(doc)
    agents["agents"].append(copy.deepcopy(doc["agents"][1]))
    with pytest.raises(ScenarioError, match=r"^agents\[4\]\.id: duplicate id"):
        scenario_from_dict(agents, memo)


def test_a_changed_item_is_checked_afresh_and_refused_naming_its_field() -> None:
    doc = _doc()
    memo = ParseMemo()
    scenario_from_dict(doc, memo)
    bad = copy.deepcopy(doc)
    bad["tasks"][3]["reward"] = -1.0  # same id, another object: not the one checked before
    with pytest.raises(ScenarioError, match=r"^tasks\[3\]\.reward"):
        scenario_from_dict(bad, memo)
