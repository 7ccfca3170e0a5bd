"""The improvement phase's rounds over a lossy network (``session/phase.py``), driven by hand:
messages are delivered in a shuffled order, some never; every agent still ends on the same paths
(the in-process rounds' when nothing is lost; the last paths all computed alike when a round
times out; the agreed state when round 0 does)."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np

from aicbba_daemon.algorithms.improve import improve_paths
from aicbba_daemon.algorithms.phase import PhaseAgent
from aicbba_daemon.core.generate import generate
from aicbba_daemon.session.phase import PhaseRound

TIMEOUT = 1.0


def _setup(n: int = 3, m: int = 18, seed: int = 4):
    scn = generate("uniform", n, m, seed=seed)
    p = scn.problem
    paths: list[list[int]] = [[] for _ in range(n)]
    for j in range(m):  # a poor but feasible allocation: the phase has work to do
        i = j % n
        if p.eligible[i, j] and len(paths[i]) < 2:
            paths[i].append(j)
    rounds = [
        PhaseRound(
            i,
            n,
            "k",
            range(n),
            paths[i],
            lambda agreed, i=i: PhaseAgent(p, i, agreed),
            0.0,
            resend_s=0.1,
            round_timeout_s=TIMEOUT,
        )
        for i in range(n)
    ]
    return p, paths, rounds


def _run(rounds: list[PhaseRound], lost: Callable[[int, int, dict], bool], until: float = 20.0) -> float:
    """Tick every 10 ms: each due message goes (through JSON, shuffled) to every other agent
    unless ``lost(sender, receiver, msg)``; returns the time every agent ended and fell quiet."""
    rng, t = np.random.default_rng(0), 0.0
    while t < until:
        for r in rounds:
            r.work(t)
        out = [(r.index, json.loads(json.dumps(r.message(t)))) for r in rounds if r.due(t, waiting=True)]
        for k, msg in [out[i] for i in rng.permutation(len(out))]:
            for r in rounds:
                if r.index != k and not lost(k, r.index, msg):
                    r.receive(msg, t)
        if all(r.done for r in rounds) and len({r.final for r in rounds}) == 1 and t > 3 * TIMEOUT:
            return t
        t += 0.01
    raise AssertionError("the phase did not end")


def test_without_loss_every_agent_ends_on_the_in_process_paths():
    p, paths, rounds = _setup()
    _run(rounds, lambda k, i, msg: False)
    ref = improve_paths(p, paths, incremental=False)
    assert ref.rounds >= 3 and all(r.paths == ref.paths for r in rounds)
    assert all(r.final == ref.rounds and not r.timed_out for r in rounds)
    assert all(r.final_moves == rounds[0].final_moves for r in rounds) and sum(rounds[0].final_moves.values()) > 0


def test_a_round_that_times_out_on_one_agent_ends_every_agent_there():
    """Agent 2's messages of round 2 on never reach agent 0: agent 0 times out in round 2 while
    the others may go on; its final round makes them go back: all end on round 2's paths."""
    p, paths, rounds = _setup()
    _run(rounds, lambda k, i, msg: k == 2 and i == 0 and msg["round"] >= 2)
    assert rounds[0].timed_out and all(r.final == 2 for r in rounds)
    assert all(3 in r.history for r in rounds[1:])  # they had gone on to round 3, and went back
    assert all(r.paths == rounds[0].history[2] for r in rounds)
    ref = improve_paths(p, paths, incremental=False, max_rounds=1)
    assert rounds[0].paths == ref.paths  # round 2 begins with what round 1 made


def test_a_silent_agent_in_round_zero_leaves_the_agreed_state():
    _, _, rounds = _setup()
    _run(rounds, lambda k, i, msg: k == 1)
    assert all(r.final == 0 and r.paths is None and r.final_moves == {} for r in rounds)


def test_a_lost_message_is_re_sent_and_costs_no_timeout():
    p, paths, rounds = _setup()
    first: set[tuple[int, int, int]] = set()

    def lose_first(k: int, i: int, msg: dict) -> bool:  # the first copy of every round's message is lost
        seen = (k, i, msg["round"]) in first
        first.add((k, i, msg["round"]))
        return not seen

    _run(rounds, lose_first)
    ref = improve_paths(p, paths, incremental=False)
    assert all(r.paths == ref.paths and not r.timed_out for r in rounds)
    assert all(r.sent > 2 * ref.rounds for r in rounds)  # each round's message went at least twice
