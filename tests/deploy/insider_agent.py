"""An insider: the real agent daemon (``aicbba_daemon.daemon.entry``) whose bids carry forged
stamps of other agents, as a daemon run with one agent's certificate could send them.

``python tests/deploy/insider_agent.py VARIANT COUNT VICTIMS -- ENTRY FLAGS...``: the first
COUNT bids from 0.2 s into each mission are forged (:func:`insider.forge`), VICTIMS a comma list of agent
indices; everything else is the unchanged daemon.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

from insider import forge  # this folder is sys.path[0] when run as a script

from aicbba_daemon.core.cbba import BidMessage
from aicbba_daemon.daemon import agent, entry

#: The forgeries start this long into each mission: earlier bids can reach receivers that have not
#: read the mission yet, which drop them as early without looking at their stamps.
DELAY_S = 0.2


def main(argv: list[str]) -> int:
    variant, count, victims = argv[0], int(argv[1]), [int(v) for v in argv[2].split(",")]
    real = agent.encode_bid
    state = {"mission": "", "left": 0, "t0": 0.0}

    def encode_bid(msg: BidMessage, mission: str) -> bytes:
        if mission != state["mission"]:
            state.update(mission=mission, left=count, t0=time.monotonic())
        if state["left"] > 0 and time.monotonic() - state["t0"] >= DELAY_S:
            state["left"] -= 1
            msg = replace(msg, s=forge(variant, msg.s, msg.sender, victims, time.monotonic() - state["t0"]))
        return real(msg, mission)

    agent.encode_bid = encode_bid  # type: ignore[assignment]
    return entry.main(argv[argv.index("--") + 1 :])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
