"""Time matching of GPS fixes and headings to segmentation frames (no ROS).

A segmentation frame is stamped when its camera image was taken; the GPS fix and
the heading arrive on their own topics at their own rates. Each frame takes the
pose nearest in stamp within ``max_pose_age`` seconds. Where fixes exist on both
sides of the frame within that age, the position is interpolated linearly in
time (a vehicle at 15 m/s moves 1.5 m between 10 Hz fixes, the width of a lane
marking's error budget); the heading is interpolated the short way round. A
frame never waits for a later sample: whatever has arrived is used, so the
latency of the node does not depend on the GPS rate.

When a stream's stamps go backwards (a bag that loops, a restarted driver), that
stream's history is dropped, so a frame is never matched against samples of a
previous pass.
"""
from __future__ import annotations

import bisect
import math
import threading
from dataclasses import dataclass

from .geo import GeoPose


@dataclass(frozen=True)
class PoseMatch:
    """The pose for one frame, or why there is none.

    ``age_s`` is the largest time between the frame and a sample that was used
    (for an interpolated value: the nearer of its two neighbours); ``missing``
    names the streams without a match ("fix", "heading").
    """

    pose: GeoPose | None
    age_s: float
    reason: str = ""
    interpolated: bool = False
    missing: tuple[str, ...] = ()


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class _Series:
    """Stamped samples of one stream in stamp order, bounded in length."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.stamps: list[float] = []
        self.values: list[tuple[float, ...]] = []
        self.resets = 0

    def add(self, stamp: float, value: tuple[float, ...]) -> None:
        if self.stamps and stamp < self.stamps[-1]:
            self.stamps.clear()
            self.values.clear()
            self.resets += 1
        if self.stamps and stamp == self.stamps[-1]:
            self.values[-1] = value
            return
        self.stamps.append(stamp)
        self.values.append(value)
        if len(self.stamps) > self.capacity:
            del self.stamps[0]
            del self.values[0]

    def clear(self) -> None:
        self.stamps.clear()
        self.values.clear()

    def neighbours(self, stamp: float) -> tuple[int | None, int | None]:
        """Indices of the last sample at or before ``stamp`` and the first after it."""
        i = bisect.bisect_right(self.stamps, stamp)
        return (i - 1 if i > 0 else None), (i if i < len(self.stamps) else None)


class PoseBuffer:
    """Recent fixes and headings; :meth:`match` gives the pose of a frame stamp.

    Thread-safe: the subscription callbacks add samples while the worker thread
    matches frames.
    """

    def __init__(self, max_pose_age: float, capacity: int = 512) -> None:
        self.max_pose_age = max_pose_age
        self._fixes = _Series(capacity)
        self._headings = _Series(capacity)
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)

    @property
    def max_pose_age(self) -> float:
        return self._max_pose_age

    @max_pose_age.setter
    def max_pose_age(self, value: float) -> None:
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"max_pose_age must be a positive number of seconds, got {value}")
        self._max_pose_age = float(value)

    @property
    def resets(self) -> int:
        """How often a stream's stamps went backwards and its history was dropped."""
        return self._fixes.resets + self._headings.resets

    def add_fix(self, stamp: float, lat: float, lon: float) -> None:
        """A GPS position (degrees) at ``stamp`` (seconds). The caller has checked it is a real fix."""
        with self._lock:
            self._fixes.add(stamp, (lat, lon))
            self._arrived.notify_all()

    def add_heading(self, stamp: float, yaw: float) -> None:
        """An ENU yaw (radians, CCW from east) at ``stamp`` (seconds)."""
        with self._lock:
            self._headings.add(stamp, (yaw,))
            self._arrived.notify_all()

    def clear(self) -> None:
        with self._lock:
            self._fixes.clear()
            self._headings.clear()

    def wait_for(self, stamp: float, timeout: float) -> bool:
        """Wait up to ``timeout`` s until both streams have a sample at or after ``stamp``; True if they do.

        For a frame that found no pose because its fix or heading is still on the way (topics are not
        ordered against each other): the node waits this briefly before giving up on the frame.
        """
        def caught_up() -> bool:
            return all(series.stamps and series.stamps[-1] >= stamp for series in (self._fixes, self._headings))

        with self._arrived:
            return self._arrived.wait_for(caught_up, timeout)

    def match(self, stamp: float) -> PoseMatch:
        """The pose at ``stamp``, or a :class:`PoseMatch` without pose and with the reason."""
        with self._lock:
            fix = self._lookup(self._fixes, stamp, angular=False)
            heading = self._lookup(self._headings, stamp, angular=True)
        problems, missing = [], []
        if isinstance(fix, str):
            problems.append(f"GPS fix: {fix}")
            missing.append("fix")
        if isinstance(heading, str):
            problems.append(f"heading: {heading}")
            missing.append("heading")
        if problems:
            ages = [m[1] for m in (fix, heading) if not isinstance(m, str)]
            return PoseMatch(None, max(ages) if ages else math.nan, "; ".join(problems), missing=tuple(missing))
        (lat, lon), fix_age, fix_interp = fix
        (yaw,), heading_age, heading_interp = heading
        return PoseMatch(GeoPose(lat, lon, _wrap(yaw)), max(fix_age, heading_age), "", fix_interp or heading_interp)

    def _lookup(self, series: _Series, stamp: float, angular: bool) -> tuple[tuple[float, ...], float, bool] | str:
        if not series.stamps:
            return "none received"
        before, after = series.neighbours(stamp)
        limit = self._max_pose_age
        gap_before = stamp - series.stamps[before] if before is not None else math.inf
        gap_after = series.stamps[after] - stamp if after is not None else math.inf
        if gap_before <= limit and gap_after <= limit:
            t0, t1 = series.stamps[before], series.stamps[after]
            w = (stamp - t0) / (t1 - t0)
            v0, v1 = series.values[before], series.values[after]
            if angular:
                value = tuple(a + w * _wrap(b - a) for a, b in zip(v0, v1))
            else:
                value = tuple(a + w * (b - a) for a, b in zip(v0, v1))
            return value, min(gap_before, gap_after), True
        nearest = before if gap_before <= gap_after else after
        gap = min(gap_before, gap_after)
        if gap > limit:
            return f"nearest is {gap:.3f} s from the frame (max_pose_age {limit:g} s)"
        return series.values[nearest], gap, False
