"""An insider (issue 17's stamp poisoning): the real agent daemon (:mod:`aicbba_daemon.daemon.entry`)
whose own bids carry forged stamps of other agents, as a daemon run with one agent's certificate
could send them. The fault campaign's ``insider`` class and the deploy tests run it.

``python -m aicbba_daemon.experiments.insider VARIANT COUNT VICTIMS -- ENTRY FLAGS...``: the first
COUNT bids from :data:`DELAY_S` into each mission are forged (:func:`forge`) and sent one per
period, VICTIMS a comma list of agent indices; everything else is the unchanged daemon.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from ..core.stamps import MAX_STAMP

VARIANTS = ("one_max", "all_max", "one_under_max", "all_under_max", "ramp")

#: The forgeries start this long into each mission: earlier bids can reach receivers that have not
#: read the mission yet, which drop them as early without looking at their stamps.
DELAY_S = 0.2


def forge(variant: str, s: np.ndarray, me: int, victims: list[int], elapsed_s: float) -> np.ndarray:
    """The forged clock vector: victims' stamps at the wire maximum, one under it, or a ramp that
    starts plausible (200 ms ahead) and gains 2 s a second on the victims' real clocks."""
    out = s.copy()
    targets = victims[:1] if variant.startswith("one") else victims
    if variant.endswith("under_max"):
        out[targets] = MAX_STAMP - 1
    elif variant.endswith("max"):
        out[targets] = MAX_STAMP
    else:
        out[targets] = s[targets] + int(200 + 2000 * elapsed_s)
    return out


def main(argv: list[str]) -> int:
    """Install the forging encoder in the daemon's module, then run the daemon's own entry."""
    from ..core.cbba import BidMessage
    from ..daemon import agent, entry
    from ..session.session import AgentSession
    from ..transport.deltas import Outbox

    if len(argv) < 4 or argv[3] != "--" or argv[0] not in VARIANTS:
        print(f"usage: insider {{{','.join(VARIANTS)}}} COUNT VICTIMS -- ENTRY FLAGS...", file=sys.stderr)
        return 2
    variant, count, victims = argv[0], int(argv[1]), [int(v) for v in argv[2].split(",")]
    real = agent.encode_next
    current, left, t0 = "", 0, 0.0

    def encode_next(outbox: Outbox, msg: BidMessage, mission: str, now: float) -> bytes:
        nonlocal current, left, t0
        if mission != current:
            current, left, t0 = mission, count, time.monotonic()
        if left > 0 and time.monotonic() - t0 >= DELAY_S:
            left -= 1
            msg = replace(msg, s=forge(variant, msg.s, msg.sender, victims, time.monotonic() - t0))
        return real(outbox, msg, mission, now)  # in either form: the delta carries the forged entries

    honest_due = AgentSession.bid_due

    def bid_due(self: AgentSession, now: float) -> bool:
        """An insider sends as it likes: while forgeries are left, one bid per period (an honest
        agent sends on change only, and a small swarm agrees before the forgeries start)."""
        if left > 0 and now >= self.last_full + self.timing.period_s and now >= self.hold_until:
            return True
        return honest_due(self, now)

    agent.encode_next = encode_next  # the daemon's module looks it up at each broadcast
    AgentSession.bid_due = bid_due  # type: ignore[method-assign]
    return entry.main(argv[4:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
