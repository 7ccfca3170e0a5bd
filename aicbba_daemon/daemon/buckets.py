"""Rate caps: a token bucket, and one per key (a sender's bids or beats, an agent's statuses)."""

from __future__ import annotations


class TokenBucket:
    """``rate`` tokens per second, at most ``burst`` saved up; :meth:`take` spends one."""

    __slots__ = ("rate", "burst", "tokens", "last")

    def __init__(self, rate: float, burst: float, now: float) -> None:
        self.rate, self.burst, self.tokens, self.last = rate, burst, burst, now

    def take(self, now: float) -> bool:
        """Whether a token was available (and spend it)."""
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class TokenBuckets(dict[str, TokenBucket]):
    """One :class:`TokenBucket` per key (``rate`` and ``burst`` each), made when the key is first seen."""

    def __init__(self, rate: float, burst: float) -> None:
        super().__init__()
        self.rate, self.burst = rate, burst

    def take(self, key: str, now: float) -> bool:
        """Whether ``key``'s bucket had a token (and spend it)."""
        bucket = self.get(key)
        if bucket is None:
            bucket = self[key] = TokenBucket(self.rate, self.burst, now)
        return bucket.take(now)

    def keep(self, keys: frozenset[str]) -> None:
        """Forget the buckets of every key not in ``keys``."""
        for key in [k for k in self if k not in keys]:
            del self[key]
