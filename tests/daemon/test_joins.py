"""Newcomers join a live mission (docs/live.md, "Agents join"): a daemon with its robot's
description that is not an agent of the mission derives the mission with itself joined and puts
``join/<id>``; every agent derives the same mission (same id, same payload) and carries its state
into it. Daemons on the in-memory bus with a fake clock; the join's wire form and derivation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_agent_hardening import EPOCH, KEYS, TickedSwarm

from aicbba_daemon.core.cbba import LOCK_BID
from aicbba_daemon.core.generate import generate
from aicbba_daemon.daemon.agent import AgentDaemon
from aicbba_daemon.daemon.config import AgentConfig, check_description
from aicbba_daemon.daemon.joins import joined_mission
from aicbba_daemon.daemon.tasks import child_mission
from aicbba_daemon.transport.joins import MAX_JOIN_BYTES, Join, decode_join, encode_join
from aicbba_daemon.transport.plans import Progress, encode_progress
from aicbba_daemon.transport.wire import Mission, WireError, decode_mission, encode_mission


def _mission() -> Mission:
    scn = generate("uniform", 2, 4, seed=1)
    return Mission(mission_id="m1", scenario=scn.to_json(), revision=3)


def test_the_joined_mission_is_the_same_whatever_the_order_and_the_form_of_the_descriptions():
    m = _mission()
    r1 = {"id": "r1", "start": [5, 5], "energy": 100}
    r2 = {"energy_per_distance": 1.0, "start": [9.0, 9.0], "id": "r2"}
    one = joined_mission(joined_mission(m, r2), r1)
    two = joined_mission(joined_mission(m, dict(reversed(list(r1.items())))), r2)
    assert encode_mission(one) == encode_mission(two)
    assert one.joined == ("r1", "r2") and one.parent == "m1" and one.revision == 4 and one.replan == "keep"
    assert [a["id"] for a in one.scenario["agents"]] == ["a0", "a1", "r1", "r2"]
    assert decode_mission(encode_mission(one)) == one
    child = child_mission(one, add=[{"id": "t9", "position": [1, 1], "reward": 5}])
    assert child.joined == () and child.parent == one.mission_id  # newcomers are the child's own agents
    with pytest.raises(ValueError, match="description.id: duplicate id 'a0'"):
        joined_mission(m, {"id": "a0", "start": [0, 0]})
    with pytest.raises(ValueError, match=r"^description\.start"):
        joined_mission(m, {"id": "r3", "start": [0, 0, 0]})  # another dimension
    with pytest.raises(ValueError, match=r"^description\.energy"):
        joined_mission(m, {"id": "r3", "start": [0, 0], "energy": -5})


def test_a_join_and_a_mission_claiming_joins_are_checked():
    data = encode_join(Join("r1", {"id": "r1", "start": [1, 2]}))
    assert decode_join(data, agent="r1") == Join("r1", {"id": "r1", "start": [1, 2]})
    with pytest.raises(WireError, match="agent: 'r1' does not match"):
        decode_join(data, agent="r2")
    obj = json.loads(data)
    with pytest.raises(WireError, match="description: must be an agent object whose id is 'r1'"):
        decode_join(json.dumps({**obj, "description": {"id": "r2", "start": [0, 0]}}).encode(), agent="r1")
    with pytest.raises(WireError, match="over the cap"):
        decode_join(b" " * (MAX_JOIN_BYTES + 1), agent="r1")
    m = joined_mission(_mission(), {"id": "r1", "start": [5, 5]})
    raw = encode_mission(m)
    for bad in (("r2",), ("r1", "r1"), ("r1", "a1"), ("a0", "a1", "r1", "x")):
        from dataclasses import replace

        with pytest.raises(WireError, match="joined"):
            decode_mission(encode_mission(replace(m, joined=bad)))
    assert decode_mission(raw).joined == ("r1",)


def test_a_robot_description_is_checked_naming_the_field():
    assert check_description({"start": [1, 2]}, "r1") == {"start": [1, 2], "id": "r1"}
    with pytest.raises(ValueError, match="describe.id: 'r2' is not this agent's id 'r1'"):
        check_description({"id": "r2", "start": [1, 2]}, "r1")
    with pytest.raises(ValueError, match=r"^describe\.capacity"):
        check_description({"start": [1, 2], "capacity": -1}, "r1")
    with pytest.raises(ValueError, match=r"^describe"):
        check_description({"energy": 5}, "r1")  # no start


def test_a_newcomer_joins_a_running_swarm_and_every_agent_runs_the_same_mission():
    sw = TickedSwarm(generate("uniform", 3, 9, seed=3), heuristic="H1")  # H2's equal bids go to the lower index
    sw.converge()
    aid, d = next((a, d) for a, d in sw.daemons.items() if len(d.run_.state.path) >= 2)
    locked = d.run_.state.path[-1]
    tid = sw.scn.task_ids[locked]
    sw.orch.put(KEYS.progress(aid), encode_progress(Progress(agent=aid, mission="m1", event="started", task=tid)))
    sw.converge()
    other = next(j for j in range(sw.scn.n_tasks) if j != locked and sw.state(aid).z[j] >= 0)
    spot = sw.scn.tasks[other]
    desc = {"start": list(spot.position), "energy": 1e6}  # on a task, with all it needs: it bids best there
    new = AgentDaemon(
        AgentConfig(id="r0", swarm=KEYS.swarm, describe=desc),
        sw.bus.open(),
        clock=sw.clock,
        wall=lambda: EPOCH + sw.clock.t,
    )
    new.start()
    sw.daemons["r0"] = new
    sw.run(0.5)
    sw.converge()
    ids = {x.run_.mission.mission_id for x in sw.daemons.values()}
    assert len(ids) == 1 and ids.pop().startswith("m1+")
    payloads = {x.plans.mission for x in sw.daemons.values()}
    assert len(payloads) == 1  # held/<id> serves one payload on every agent
    run = new.run_
    assert run.scn.agent_ids == (*sw.scn.agent_ids, "r0") and run.mission.joined == ("r0",)
    assert all(x.counters["joins"] == 1 for a, x in sw.daemons.items() if a != "r0")
    views = [x.run_.state for x in sw.daemons.values()]
    assert all(np.array_equal(v.z, views[0].z) for v in views)  # one agreed view
    j = run.scn.task_index[tid]
    assert all(v.z[j] == run.scn.agent_index[aid] and v.y[j] >= LOCK_BID for v in views)  # the lock held
    assert spot.id in [run.scn.task_ids[t] for t in run.state.path]  # it took the task it stands on


def test_bad_joins_are_counted_and_change_nothing():
    sw = TickedSwarm(generate("uniform", 2, 4, seed=1))
    sw.converge()
    before = {a: d.run_.mission.mission_id for a, d in sw.daemons.items()}
    sw.orch.put(KEYS.join("r9"), encode_join(Join("r0", {"id": "r0", "start": [0, 0]})))  # another key's
    sw.orch.put(KEYS.join("a0"), encode_join(Join("a0", {"id": "a0", "start": [0, 0]})))  # already an agent
    sw.orch.put(KEYS.join("r1"), encode_join(Join("r1", {"id": "r1", "start": [0, 0, 0]})))  # another dimension
    sw.orch.put(KEYS.join("r2"), b"{not json")
    sw.run(0.3)
    assert {a: d.run_.mission.mission_id for a, d in sw.daemons.items()} == before
    c = sw.daemons["a1"].counters
    assert c["invalid_join/r9"] == 1 and c["invalid_join/r1"] == 1 and c["invalid_join/r2"] == 1
    assert c["joins"] == 0
