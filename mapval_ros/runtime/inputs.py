"""Per-input bookkeeping for the ``inputs`` diagnostic: rates, staleness, rejected messages (no ROS).

Times are the node's monotonic wall clock at arrival, not message stamps: a
replayed bag's stamps are hours old, but whether data still arrives is a
question about now.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field


@dataclass
class InputStats:
    """Arrivals of one input over the last ``window_s`` seconds, and its rejections."""

    topic: str
    window_s: float = 5.0
    arrivals: deque[float] = field(default_factory=deque)
    received: int = 0
    rejected: int = 0
    lost: int = 0
    last_error: str = ""
    last_arrival: float = -math.inf

    def arrived(self, now: float) -> None:
        self.received += 1
        self.last_arrival = now
        self.arrivals.append(now)
        while self.arrivals and self.arrivals[0] < now - self.window_s:
            self.arrivals.popleft()

    def reject(self, reason: str) -> None:
        self.rejected += 1
        self.last_error = reason

    def rate_hz(self, now: float) -> float:
        """Messages per second over the window (0 when fewer than two recent arrivals)."""
        cutoff, old = now - self.window_s, 0
        for t in self.arrivals:  # in arrival order: those before the window are the first few (counted, not copied)
            if t >= cutoff:
                break
            old += 1
        recent = len(self.arrivals) - old
        if recent < 2:
            return 0.0
        first = self.arrivals[old]
        span = max(now - first, self.arrivals[-1] - first)
        return (recent - 1) / span if span > 0 else 0.0

    def age_s(self, now: float) -> float:
        """Seconds since the last message (inf when none came)."""
        return now - self.last_arrival


class InputMonitor:
    """All inputs of the node; thread-safe (callbacks write, the worker and the timer read)."""

    def __init__(self, topics: dict[str, str]) -> None:
        self._lock = threading.Lock()
        self.inputs = {key: InputStats(topic) for key, topic in topics.items()}

    def arrived(self, key: str) -> float:
        with self._lock:  # the clock read under the lock: each input's arrivals stay in time order
            now = time.monotonic()
            self.inputs[key].arrived(now)
        return now

    def reject(self, key: str, reason: str) -> None:
        with self._lock:
            self.inputs[key].reject(reason)

    def lost(self, key: str, count: int) -> None:
        """Messages the middleware reports lost on the way (best-effort QoS, full queues)."""
        with self._lock:
            self.inputs[key].lost += count

    def last_error(self, key: str) -> str:
        with self._lock:
            return self.inputs[key].last_error

    def stale(self, timeout_s: float) -> list[str]:
        """A reason for each input that never came or has been silent longer than ``timeout_s``."""
        now = time.monotonic()
        reasons = []
        with self._lock:
            for stats in self.inputs.values():
                age = stats.age_s(now)
                if math.isinf(age):
                    reasons.append(f"no message on {stats.topic}")
                elif age > timeout_s:
                    reasons.append(f"{stats.topic} silent for {age:.1f} s")
        return reasons

    def values(self) -> list[tuple[str, object]]:
        """Key/values for the diagnostic: rate, age, counts and the last rejection of each input."""
        now = time.monotonic()
        out: list[tuple[str, object]] = []
        with self._lock:
            for key, stats in self.inputs.items():
                age = stats.age_s(now)
                out += [
                    (f"{key}_topic", stats.topic),
                    (f"{key}_rate_hz", stats.rate_hz(now)),
                    (f"{key}_age_s", age if math.isfinite(age) else math.nan),
                    (f"{key}_received", stats.received),
                    (f"{key}_rejected", stats.rejected),
                    (f"{key}_lost", stats.lost),
                ]
                if stats.last_error:
                    out.append((f"{key}_last_error", stats.last_error))
        return out
