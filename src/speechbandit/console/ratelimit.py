"""Token-bucket rate limits, per key (a device, an IP address).

Examples
--------
>>> now = [0.0]
>>> limits = RateLimiter(capacity=2, per_second=1.0, clock=lambda: now[0])
>>> [limits.allow("10.0.0.7") for _ in range(3)]
[True, True, False]
>>> now[0] = 1.0
>>> limits.allow("10.0.0.7"), limits.allow("10.0.0.8")
(True, True)
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable

from ..checks import number

__all__ = ["RateLimiter", "TokenBucket"]

_POSITIVE = number(low=0, low_open=True)


class TokenBucket:
    """``capacity`` requests at once, refilled at ``per_second``; not thread-safe alone."""

    def __init__(self, capacity: float, per_second: float, now: float) -> None:
        self.capacity = _POSITIVE("capacity", capacity)
        self.per_second = _POSITIVE("per_second", per_second)
        self.tokens = self.capacity
        self.updated = now

    def _refill(self, now: float) -> None:
        elapsed = max(0.0, now - self.updated)
        self.tokens = min(self.capacity, self.tokens + elapsed * self.per_second)
        self.updated = now

    def has(self, now: float) -> bool:
        """Whether a token is there, without spending it."""
        self._refill(now)
        return self.tokens >= 1.0

    def take(self, now: float) -> bool:
        """Spend one token if there is one."""
        self._refill(now)
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class RateLimiter:
    """One :class:`TokenBucket` per key, keeping the ``max_keys`` most recently used."""

    def __init__(
        self,
        capacity: float,
        per_second: float,
        *,
        max_keys: int = 10_000,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        TokenBucket(capacity, per_second, 0.0)  # validates
        max_keys = int(number(integer=True, low=1)("max_keys", max_keys))
        self.capacity, self.per_second, self.max_keys = capacity, per_second, max_keys
        self._clock = clock
        self._buckets: OrderedDict[Hashable, TokenBucket] = OrderedDict()
        self._lock = threading.Lock()

    def _bucket(self, key: Hashable, now: float) -> TokenBucket:
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = self._buckets[key] = TokenBucket(self.capacity, self.per_second, now)
            if len(self._buckets) > self.max_keys:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
        return bucket

    def allow(self, key: Hashable) -> bool:
        """Whether ``key`` may make one more request now (spending a token if so)."""
        with self._lock:
            now = self._clock()
            return self._bucket(key, now).take(now)

    def has(self, key: Hashable) -> bool:
        """Whether ``key`` has a token left now, without spending it (see :meth:`allow`)."""
        with self._lock:
            now = self._clock()
            return self._bucket(key, now).has(now)
