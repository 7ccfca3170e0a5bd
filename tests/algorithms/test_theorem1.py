"""Theorem 1 of Choi, Brunet & How (2009) at realistic sizes: with DMG bids (H2) CBBA = SGA.

The hypothesis properties cover small scenarios; these cases are 10 agents x 40 tasks, where an
agent can extend its bundle while a better task is held elsewhere for a while (the case that
``CbbaEngine._release_behind_rivals`` handles). Message loss and delay must not change the result.
"""

import pytest

from aicbba_daemon.core.generate import FAMILIES, generate
from aicbba_daemon.sim.simulator import SimConfig
from aicbba_daemon.solve import solve

# (family, seed) pairs that settled away from SGA before the rival release existed, plus others
CASES = [("uniform", 10), ("tight", 7), ("hetero", 0), ("hetero", 11)] + [(f, 3) for f in FAMILIES]


@pytest.mark.parametrize("family, seed", CASES)
def test_cbba_with_dmg_bids_equals_sequential_greedy(family, seed):
    """Synchronous CBBA with H2 gives exactly the SGA assignment, in the same order."""
    scn = generate(family, 10, 40, seed)
    assert solve(scn, "cbba", "H2").assignment == solve(scn, "greedy", "H2").assignment


@pytest.mark.parametrize(
    "faults",
    [{"drop": 0.3}, {"delay": 3}, {"drop": 0.3, "delay": 2, "topology": "ring"}],
    ids=["drop", "delay", "drop-delay-ring"],
)
@pytest.mark.parametrize("family", ["uniform", "depot", "hetero"])
def test_faults_do_not_change_the_dmg_allocation(family, faults):
    """Under loss and delay CBBA with H2 still converges, conflict-free, to the fault-free allocation."""
    scn = generate(family, 10, 40, 4)
    clean = solve(scn, "cbba", "H2").to_json()
    faulty = solve(scn, "cbba", "H2", network=SimConfig(seed=4, **faults)).to_json()
    assert faulty["converged"] and faulty["conflicts"] == 0
    assert faulty["assignment"] == clean["assignment"]
    assert faulty["metrics"]["rounds"] >= clean["metrics"]["rounds"]
