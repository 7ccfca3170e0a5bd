"""Seeded fault injection between the engine and the wire (simulator and daemons alike).

Every message on a link (sender -> receiver) is dropped with probability ``drop``; a message that
survives is delivered after ``latency + U(-jitter, +jitter)`` (clipped at 0) and, with probability
``duplicate``, delivered a second time after an independently drawn delay. The simulator uses
rounds as the unit of delay (``latency`` = extra rounds, drawn as integers in 0..latency when
``uniform_rounds`` is set); the daemons use milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FaultConfig:
    """What to inject. Probabilities in [0, 1); delays non-negative (ms for daemons, rounds for the simulator)."""

    drop: float = 0.0
    latency: float = 0.0
    jitter: float = 0.0
    duplicate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise ValueError(f"{name}: must be a probability in [0, 1) (got {p})")
        for name in ("latency", "jitter"):
            v = getattr(self, name)
            if not v >= 0.0:
                raise ValueError(f"{name}: must be >= 0 (got {v})")

    @property
    def active(self) -> bool:
        return bool(self.drop or self.latency or self.jitter or self.duplicate)


class FaultInjector:
    """Decides, per message and link, whether and when it is delivered; one seeded RNG."""

    def __init__(self, config: FaultConfig, seed: int = 0, *, stream: int = 0) -> None:
        self.config = config
        self._seed = (seed, stream)
        self._rng: np.random.Generator | None = None
        self.dropped = 0
        self.duplicated = 0

    @property
    def rng(self) -> np.random.Generator:
        """The seeded RNG, made at its first draw (an injector without faults never draws: a
        live mission's every child makes two per agent)."""
        if self._rng is None:
            self._rng = np.random.default_rng(list(self._seed))
        return self._rng

    def _delay(self) -> float:
        c = self.config
        d = c.latency
        if c.jitter:
            d += self.rng.uniform(-c.jitter, c.jitter)
        return max(0.0, d)

    def deliveries(self) -> list[float]:
        """Delays of the copies of one message on one link: ``[]`` when dropped."""
        c = self.config
        if c.drop and self.rng.random() < c.drop:
            self.dropped += 1
            return []
        out = [self._delay()]
        if c.duplicate and self.rng.random() < c.duplicate:
            self.duplicated += 1
            out.append(self._delay())
        return out

    def round_deliveries(self) -> list[int]:
        """As :meth:`deliveries`, in whole rounds: each copy waits U{0..latency} extra rounds."""
        c = self.config
        if c.drop and self.rng.random() < c.drop:
            self.dropped += 1
            return []
        hi = int(c.latency)
        out = [int(self.rng.integers(0, hi + 1)) if hi else 0]
        if c.duplicate and self.rng.random() < c.duplicate:
            self.duplicated += 1
            out.append(int(self.rng.integers(0, hi + 1)) if hi else 0)
        return out
