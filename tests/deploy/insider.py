"""The forgeries of an insider holding one agent's certificate (issue 17's stamp poisoning):
:func:`forge` rewrites the clock vector of one of its real bids. ``insider_agent.py`` runs the
real daemon with it."""

from __future__ import annotations

import numpy as np

from aicbba_daemon.core.stamps import MAX_STAMP

VARIANTS = ("one_max", "all_max", "one_under_max", "all_under_max", "ramp")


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
