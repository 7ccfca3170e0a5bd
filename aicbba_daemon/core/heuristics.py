"""The paper's four bidding heuristics (Chekakta et al. 2024, eq. 6) and their degenerate cases.

For inserting task j into agent i's path, with gamma the task's reward, dE the least extra energy
over every insertion position and E_rem the budget left after the current path:

- ``H1 = gamma - dE``: the true marginal score (eq. 5).
- ``H2 = gamma``: reward only; always DMG (an insertion never becomes cheaper to afford).
- ``H3 = gamma / dE``: reward per unit of extra energy.
- ``H4 = (gamma - dE) / E_rem``: marginal score relative to the energy left.

Degenerate cases, defined here once:

- ``dE = 0`` (the task lies on the path): H3 divides by ``EPS`` instead, so a free task is the
  most attractive one.
- Unlimited energy (``E_rem = inf``): H4 divides by 1, i.e. it equals H1 for that agent.
- ``E_rem = 0``: H4 divides by ``EPS`` (only free insertions are feasible then).
- Zero capacity, a missing capability or a broken budget: no bid (score 0, never placed).

A bid is only ever placed with a positive score, so a heuristic value <= 0 means "no bid".
"""

from __future__ import annotations

import numpy as np

from .catalog import HEURISTICS  # the names live in the light catalog

#: Heuristics whose scores are DMG by construction (see the module docstring).
DMG_HEURISTICS = frozenset({"H2"})
#: Floor on the denominators of H3 and H4 (energy units).
EPS = 1e-6


def check_heuristic(name: str) -> str:
    """Return ``name`` if it is a heuristic, else raise ValueError naming the field."""
    if name not in HEURISTICS:
        raise ValueError(f"heuristic: unknown '{name}' (choose from {', '.join(HEURISTICS)})")
    return name


def bid_scores(heuristic: str, gamma: np.ndarray, d_energy: np.ndarray, e_rem: float) -> np.ndarray:
    """Raw heuristic scores of every candidate task (no feasibility applied)."""
    if heuristic == "H1":
        return gamma - d_energy
    if heuristic == "H2":
        return gamma.astype(float, copy=True)
    if heuristic == "H3":
        return gamma / np.maximum(d_energy, EPS)
    if heuristic == "H4":
        denom = 1.0 if np.isinf(e_rem) else max(e_rem, EPS)
        return (gamma - d_energy) / denom
    raise ValueError(f"heuristic: unknown '{heuristic}' (choose from {', '.join(HEURISTICS)})")
