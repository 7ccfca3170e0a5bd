"""One-line checks of the numbers in settings and fault plans: each returns the value as a float,
or raises ``ValueError("<name>: <problem>")`` for the CLI to print (exit 2)."""

from __future__ import annotations

import math


def check_probability(value: float, name: str) -> float:
    """``value`` if it is a probability in [0, 1)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0.0 <= value < 1.0:
        raise ValueError(f"{name}: must be a probability in [0, 1) (got {value!r})")
    return float(value)


def check_nonneg(value: float, name: str) -> float:
    """``value`` if it is a finite number >= 0."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: must be a finite number >= 0 (got {value!r})")
    return float(value)


def check_positive(value: float, name: str) -> float:
    """``value`` if it is a finite number > 0 (one rule for 0 and negatives alike)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a finite number > 0 (got {value!r})")
    return float(value)
