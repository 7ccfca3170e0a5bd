"""When a task event counts as taken (``daemon/tasks.took``), pure: on its child mission, or on
the form of it that a newcomer joined meanwhile."""

from __future__ import annotations

from aicbba_daemon.daemon.tasks import took


def _view(mission: str, parent: str | None, digests=("d", "d"), agreed=(True, True), conflicts=()) -> dict:
    agents = {f"a{i}": {"state": "live", "agreed": a, "digest": d} for i, (d, a) in enumerate(zip(digests, agreed))}
    return {"mission": mission, "parent": parent, "agents": agents, "conflicts": list(conflicts)}


def test_an_event_is_taken_on_its_child_or_the_childs_joined_form():
    child = "uniform-4x12-s1-0123abcd"
    assert took(_view(child, "uniform-4x12-s1-ffff0000"), child)
    joined = f"{child[:40]}+a1b2c3d4e5f6"  # a newcomer joined the child while the event was taken
    assert took(_view(joined, child), child)
    assert not took(_view(joined, "another-mission"), child), "a joined form of another mission"
    assert not took(_view("uniform-4x12-s1-99999999", child), child), "a grandchild (a later event) is not this one"
    assert not took(_view(child, None, digests=("d", "e")), child)
    assert not took(_view(child, None, agreed=(True, False)), child)
    assert not took(_view(child, None, conflicts=("t1",)), child)
    assert took(_view("anything", None), None), "no mission asked: any agreed one"
