"""Time matching of GPS fixes and headings to segmentation frames (no ROS).

A segmentation frame is stamped when its camera image was taken; the GPS fix and
the heading arrive on their own topics, at their own rates and in no fixed order
against the frame. A frame is validated at the pose of its own stamp, or not at all:

- a sample stamped exactly like the frame is its pose;
- otherwise the samples that bracket the stamp, both within ``max_pose_age``, are
  interpolated linearly in time (the heading the short way round). A frame whose
  later sample has not arrived yet waits for it (:meth:`PoseBuffer.wait_for`);
- a single sample serves only within ``max_nearest_age`` of the frame, which is
  kept below the frame interval: the previous frame's fix is never this frame's pose;
- two neighbouring samples that imply an impossible motion (faster than
  ``max_speed_mps``, or turning faster than ``max_yaw_rate``) are not one
  trajectory: a replayed dataset whose consecutive frames are hundreds of metres
  apart, or a driver that jumped. No sample is used across such a jump, in either
  stream (a heading is not interpolated across a jump of the fixes), neither
  interpolated nor nearest; the frame between them gets the reason instead.

The speed and turn limits allow for the scatter of the measurements themselves
(``POSITION_SLACK_M``, ``YAW_SLACK_RAD``): two fixes of a standing receiver 10 ms
apart differ by a metre, which is no 100 m/s drive.

When a stream's stamps go backwards (a bag that loops, a restarted driver), that
stream's history is dropped, so a frame is never matched against samples of a
previous pass. A jump keeps the samples on both sides (frames of the old place may
still be queued), but never combines them.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from dataclasses import dataclass

from ..geo import GeoPose, ground_distance_m

#: Position scatter of consecutive fixes allowed on top of the speed limit (m).
POSITION_SLACK_M = 3.0
#: Heading scatter of consecutive headings allowed on top of the turn-rate limit (rad).
YAW_SLACK_RAD = 0.1
_LABELS = {"fix": "GPS fix", "heading": "heading"}


@dataclass(frozen=True)
class PoseRules:
    """How far a frame may be from its samples in time, and what motion is possible between two samples."""

    max_pose_age: float = 0.3
    max_nearest_age: float = 0.02
    max_speed_mps: float = 70.0
    max_yaw_rate: float = 2.0

    def __post_init__(self) -> None:
        for name in ("max_pose_age", "max_speed_mps", "max_yaw_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.max_nearest_age) and 0 <= self.max_nearest_age <= self.max_pose_age):
            raise ValueError(
                f"max_nearest_age must be in [0, max_pose_age {self.max_pose_age:g}] s, got {self.max_nearest_age}"
            )


@dataclass(frozen=True)
class PoseMatch:
    """The pose for one frame, or why there is none.

    ``age_s`` is the largest time between the frame and a sample that was used
    (for an interpolated value: the nearer of its two neighbours); ``missing``
    names the streams without a match ("fix", "heading"); ``waiting_for`` the
    streams with no sample at or after the frame yet, whose later sample could
    still come (a frame may wait for it).
    """

    pose: GeoPose | None
    age_s: float
    reason: str = ""
    interpolated: bool = False
    missing: tuple[str, ...] = ()
    waiting_for: tuple[str, ...] = ()


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def motion_problem(angular: bool, a: tuple[float, ...], b: tuple[float, ...], dt: float, rules: PoseRules) -> str:
    """Why samples ``a`` and then ``b``, ``dt`` s later, cannot be one vehicle's motion ("" when they can)."""
    if angular:
        turn = abs(_wrap(b[0] - a[0]))
        if turn > rules.max_yaw_rate * dt + YAW_SLACK_RAD:
            return (
                f"the headings around the frame are not one trajectory: {math.degrees(turn):.0f}° in {dt:.3f} s "
                f"(more than max_yaw_rate {rules.max_yaw_rate:g} rad/s)"
            )
        return ""
    distance = ground_distance_m(a[0], a[1], b[0], b[1])
    if distance > rules.max_speed_mps * dt + POSITION_SLACK_M:
        return (
            f"the fixes around the frame are not one trajectory: {distance:.0f} m in {dt:.3f} s "
            f"(more than max_speed_mps {rules.max_speed_mps:g} m/s)"
        )
    return ""


class _Series:
    """Stamped samples of one stream in stamp order, bounded in length."""

    def __init__(self, capacity: int, angular: bool) -> None:
        self.capacity = capacity
        self.angular = angular
        self.stamps: list[float] = []
        self.values: list[tuple[float, ...]] = []
        self.resets = 0
        self.jumps = 0
        self.last_arrival = time.monotonic()  # a stream that never delivers goes silent silent_s after the start

    def add(self, stamp: float, value: tuple[float, ...], rules: PoseRules) -> None:
        self.last_arrival = time.monotonic()
        if self.stamps and stamp < self.stamps[-1]:
            self.stamps.clear()
            self.values.clear()
            self.resets += 1
        if self.stamps and stamp == self.stamps[-1]:
            self.values[-1] = value
            return
        if self.stamps and motion_problem(self.angular, self.values[-1], value, stamp - self.stamps[-1], rules):
            self.jumps += 1
        self.stamps.append(stamp)
        self.values.append(value)
        if len(self.stamps) > self.capacity:
            del self.stamps[0]
            del self.values[0]

    def clear(self) -> None:
        self.stamps.clear()
        self.values.clear()

    def lookup(
        self, stamp: float, rules: PoseRules
    ) -> tuple[tuple[float, ...], float, bool, tuple[float, float]] | str:
        """(value, age, interpolated, span of stamps it rests on) at ``stamp``, or the reason there is none."""
        if not self.stamps:
            return "none received"
        i = bisect.bisect_right(self.stamps, stamp)
        before, after = (i - 1 if i > 0 else None), (i if i < len(self.stamps) else None)
        if before is not None and self.stamps[before] == stamp:
            return self.values[before], 0.0, False, (stamp, stamp)
        if before is not None and after is not None:
            t0, t1 = self.stamps[before], self.stamps[after]
            if stamp - t0 <= rules.max_pose_age and t1 - stamp <= rules.max_pose_age:
                v0, v1 = self.values[before], self.values[after]
                w = (stamp - t0) / (t1 - t0)
                step = (lambda a, b: _wrap(b - a)) if self.angular else (lambda a, b: b - a)
                return (
                    tuple(a + w * step(a, b) for a, b in zip(v0, v1, strict=True)),
                    min(stamp - t0, t1 - stamp),
                    True,
                    (t0, t1),
                )
        gaps = [(stamp - self.stamps[before], "before", before)] if before is not None else []
        if after is not None:
            gaps.append((self.stamps[after] - stamp, "after", after))
        gap, side, nearest = min(gaps)
        if gap <= rules.max_nearest_age:
            t = self.stamps[nearest]
            return self.values[nearest], gap, False, (min(t, stamp), max(t, stamp))
        return (
            f"nearest is {gap:.3f} s {side} the frame (one sample serves within max_nearest_age "
            f"{rules.max_nearest_age:g} s, two around it within max_pose_age {rules.max_pose_age:g} s)"
        )

    def jump_within(self, start: float, end: float, rules: PoseRules) -> str:
        """Why this stream is not one trajectory between stamps ``start`` and ``end`` ("" when it is).

        Any two neighbouring samples whose interval meets (start, end) and that imply an impossible
        motion: the jump happened somewhere between them, so possibly between ``start`` and ``end``.
        """
        if end <= start:
            return ""
        i = max(bisect.bisect_right(self.stamps, start) - 1, 0)
        while i + 1 < len(self.stamps) and self.stamps[i] < end:
            if self.stamps[i + 1] > start:
                problem = motion_problem(
                    self.angular, self.values[i], self.values[i + 1], self.stamps[i + 1] - self.stamps[i], rules
                )
                if problem:
                    return problem
            i += 1
        return ""


class PoseBuffer:
    """Recent fixes and headings; :meth:`match` gives the pose of a frame stamp.

    Thread-safe: the subscription callbacks add samples while the worker thread
    matches frames.
    """

    def __init__(self, rules: PoseRules | None = None, capacity: int = 512) -> None:
        self.rules = rules or PoseRules()
        self._fixes = _Series(capacity, angular=False)
        self._headings = _Series(capacity, angular=True)
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self.waits = 0
        self.wait_seconds = 0.0

    @property
    def resets(self) -> int:
        """How often a stream's stamps went backwards and its history was dropped."""
        return self._fixes.resets + self._headings.resets

    @property
    def jumps(self) -> int:
        """How often a sample implied an impossible motion from the one before it."""
        return self._fixes.jumps + self._headings.jumps

    def add_fix(self, stamp: float, lat: float, lon: float) -> None:
        """A GPS position (degrees) at ``stamp`` (seconds). The caller has checked it is a real fix."""
        with self._lock:
            self._fixes.add(stamp, (lat, lon), self.rules)
            self._arrived.notify_all()

    def add_heading(self, stamp: float, yaw: float) -> None:
        """An ENU yaw (radians, CCW from east) at ``stamp`` (seconds)."""
        with self._lock:
            self._headings.add(stamp, (yaw,), self.rules)
            self._arrived.notify_all()

    def clear(self) -> None:
        with self._lock:
            self._fixes.clear()
            self._headings.clear()

    def _streams(self) -> tuple[tuple[str, _Series], ...]:
        return ("fix", self._fixes), ("heading", self._headings)

    def wait_for(self, stamp: float, timeout: float, silent_s: float) -> float:
        """Wait up to ``timeout`` s until each stream has a sample at or after ``stamp``; the seconds waited.

        For a frame whose later fix or heading is still on the way (topics are not ordered against
        each other). A stream that has delivered nothing for ``silent_s`` seconds (or never, that
        long after the buffer was made) is not waited for: nothing is on the way. Waits that
        blocked are counted in :attr:`waits` and :attr:`wait_seconds`.
        """

        def settled() -> bool:
            now = time.monotonic()
            return all(
                (series.stamps and series.stamps[-1] >= stamp) or now - series.last_arrival > silent_s
                for _, series in self._streams()
            )

        start = time.monotonic()
        deadline = start + timeout
        with self._arrived:
            if settled():
                return 0.0
            while not settled():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._arrived.wait(left)
            waited = time.monotonic() - start
            self.waits += 1
            self.wait_seconds += waited
            return waited

    def match(self, stamp: float) -> PoseMatch:
        """The pose at ``stamp``, or a :class:`PoseMatch` without pose and with the reason."""
        rules = self.rules
        with self._lock:
            found = {key: series.lookup(stamp, rules) for key, series in self._streams()}
            for key, value in found.items():  # a sample serves only if neither stream jumped between it and the frame
                if not isinstance(value, str):
                    jump = next(
                        filter(None, (series.jump_within(*value[3], rules) for _, series in self._streams())), ""
                    )
                    found[key] = jump or value
            waiting = tuple(
                key for key, series in self._streams() if not (series.stamps and series.stamps[-1] >= stamp)
            )
        reasons = {key: value for key, value in found.items() if isinstance(value, str)}
        samples = {key: value for key, value in found.items() if not isinstance(value, str)}
        missing = tuple(reasons)
        if missing:
            ages = [value[1] for value in samples.values()]
            by_reason: dict[str, list[str]] = {}  # one jump can refuse both streams: say it once
            for key in missing:
                by_reason.setdefault(reasons[key], []).append(_LABELS[key])
            reason = "; ".join(f"{' and '.join(names)}: {text}" for text, names in by_reason.items())
            return PoseMatch(None, max(ages) if ages else math.nan, reason, missing=missing, waiting_for=waiting)
        (lat, lon), fix_age, fix_interp, _ = samples["fix"]
        (yaw,), heading_age, heading_interp, _ = samples["heading"]
        return PoseMatch(
            GeoPose(lat, lon, _wrap(yaw)),
            max(fix_age, heading_age),
            "",
            fix_interp or heading_interp,
            waiting_for=waiting,
        )
