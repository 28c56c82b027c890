"""Self-correction over time: a GPS offset smoothed from per-frame dense results, ambiguous fixes rejected.

A GNSS error drifts slowly (metres over tens of seconds), so the offset from the
fix to the corrected pose is tracked rather than each frame's correction used
as it comes. The offset (east, north, metres; heading, radians) is a Kalman
filter with a random-walk model. A frame's correction measures it only in the
directions the scene fixes: across the road when ``confidence_across`` is at
least the threshold, along it when ``confidence_along`` is (a straight road
says nothing along itself), and the heading with the across confidence. An
innovation beyond the gate (a jump to the next street) is rejected.

ROS-free: the node feeds it results and stamps and publishes :meth:`OffsetTracker.apply`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geo import GeoPose, LocalFrame
from ..map.tile import MapTile
from ..validation.validator import FrameValidator
from .dense import DenseSearch
from .result import LocalizationResult


@dataclass(frozen=True)
class TrackerConfig:
    """Noise model and gates. Defaults: measured dense errors (0.1 m across on generated scenes) with margin."""

    #: Dice margin a direction needs before its component is used (a straight road scores ~0.001 along).
    min_confidence: float = 0.01
    #: Standard deviation of one frame's corrected position per direction (m) and heading (rad).
    measurement_m: float = 0.25
    measurement_rad: float = math.radians(0.3)
    #: Random-walk drift of the GNSS error, m/√s and rad/√s.
    drift_m: float = 0.3
    drift_rad: float = math.radians(0.2)
    #: Standard deviation of the offset before any measurement (m, rad): a GNSS fix of a few metres.
    initial_m: float = 5.0
    initial_rad: float = math.radians(5.0)
    #: Innovations beyond this many standard deviations are rejected.
    gate_sigma: float = 3.0


class OffsetTracker:
    """Tracks the offset to add to GPS fixes; ``update`` with each frame's correction, ``apply`` to a fix."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        c = self.config
        self.offset = np.zeros(2)
        self.covariance = np.eye(2) * c.initial_m**2
        self.yaw_offset = 0.0
        self.yaw_variance = c.initial_rad**2
        self.stamp: float | None = None
        self.accepted = 0
        self.rejected = 0
        self.last_reason = "no correction yet"

    @property
    def std_m(self) -> tuple[float, float]:
        """Standard deviation of the east and north offset (m)."""
        return float(math.sqrt(self.covariance[0, 0])), float(math.sqrt(self.covariance[1, 1]))

    @property
    def initialised(self) -> bool:
        return self.accepted > 0

    def _predict(self, stamp: float) -> None:
        if self.stamp is not None:
            dt = max(0.0, stamp - self.stamp)
            self.covariance += np.eye(2) * self.config.drift_m**2 * dt
            self.yaw_variance += self.config.drift_rad**2 * dt
        self.stamp = stamp if self.stamp is None else max(self.stamp, stamp)

    def _update(self, direction: np.ndarray, innovation: float, variance: float) -> None:
        """Kalman update with a measured component of the offset along the unit ``direction``."""
        gain = self.covariance @ direction / variance
        self.offset = self.offset + gain * innovation
        self.covariance = self.covariance - np.outer(gain, direction @ self.covariance)

    def update(
        self, result: LocalizationResult, stamp: float, frame: LocalFrame | None = None, fix: GeoPose | None = None
    ) -> bool:
        """Feed one frame's correction taken at ``stamp`` seconds; returns whether it was used.

        The measured offset is ``result.pose`` minus ``fix`` (default ``result.gps``):
        a search started at the tracked pose (:meth:`apply`) passes the raw fix
        here. A frame is used in the directions it is confident in, and rejected
        whole if any of them jumps beyond the gate; ``last_reason`` says which.
        ``frame`` is the local frame the offset is measured in (default: one at the fix).
        """
        self._predict(stamp)
        c = self.config
        if not result.corrected:
            self.rejected += 1
            self.last_reason = f"not corrected: {result.reason}"
            return False
        fix = fix or result.gps
        frame = frame or LocalFrame(fix.lat, fix.lon)
        gx, gy = frame.to_local(fix.lat, fix.lon)
        px, py = frame.to_local(result.pose.lat, result.pose.lon)
        shift = np.array([float(px - gx), float(py - gy)])
        along = np.array([math.cos(result.road_yaw), math.sin(result.road_yaw)])
        across = np.array([-along[1], along[0]])
        measured = []
        for name, direction, confidence in (
            ("across", across, result.confidence_across),
            ("along", along, result.confidence_along),
        ):
            if confidence >= c.min_confidence:  # NaN fails too
                innovation = float(direction @ (shift - self.offset))
                variance = float(direction @ self.covariance @ direction) + c.measurement_m**2
                measured.append((name, direction, innovation, variance))
        if not measured:
            self.rejected += 1
            self.last_reason = "ambiguous: confidence below threshold in both directions"
            return False
        jumps = [m[0] for m in measured if m[2] ** 2 > c.gate_sigma**2 * m[3]]
        if jumps:
            self.rejected += 1
            self.last_reason = f"gated out: {' and '.join(jumps)} jump beyond {c.gate_sigma:g} σ"
            return False
        for _, direction, _, _ in measured:
            # Sequential scalar updates; each recomputes its innovation with the offset so far.
            innovation = float(direction @ (shift - self.offset))
            variance = float(direction @ self.covariance @ direction) + c.measurement_m**2
            self._update(direction, innovation, variance)
        if measured[0][0] == "across":
            turn = math.radians(result.heading_change_deg) + math.remainder(result.gps.yaw - fix.yaw, 2 * math.pi)
            innovation = turn - self.yaw_offset
            variance = self.yaw_variance + c.measurement_rad**2
            if innovation * innovation <= c.gate_sigma**2 * variance:
                gain = self.yaw_variance / variance
                self.yaw_offset += gain * innovation
                self.yaw_variance *= 1.0 - gain
        self.accepted += 1
        self.last_reason = "used " + " and ".join(m[0] for m in measured)
        return True

    def apply(self, gps: GeoPose, frame: LocalFrame | None = None) -> GeoPose:
        """The fix ``gps`` moved by the tracked offset (heading too)."""
        frame = frame or LocalFrame(gps.lat, gps.lon)
        x, y = frame.to_local(gps.lat, gps.lon)
        lat, lon = frame.to_geodetic(float(x) + self.offset[0], float(y) + self.offset[1])
        return GeoPose(float(lat), float(lon), math.remainder(gps.yaw + self.yaw_offset, 2 * math.pi))


#: Search radius of the node's self-correction (m): the search starts at the tracked pose, so once the
#: tracker has converged it only needs to cover the drift between frames; 8 m also catches a first fix
#: 1.6σ off for a 5 m GNSS error, at a third of the cost of the 15 m offline default.
SELF_RADIUS_M = 8.0


class SelfCorrection:
    """The node's ``correction: self``: a dense search on the incoming segmentation, smoothed over time.

    Each frame is searched around the tracked pose (the fix plus the offset so
    far) within ``radius``; the tracker learns the offset from the raw fix. The
    pose to validate at is the tracked one, never the frame's own best fit: a
    frame is not validated against the map pulled onto itself (docs/localization.md, *Self-correction in the node*).
    """

    def __init__(self, radius: float = SELF_RADIUS_M, config: TrackerConfig | None = None) -> None:
        self.radius = float(radius)
        self.config = config
        self.tracker = OffsetTracker(config)
        self._search: DenseSearch | None = None

    def reset(self) -> None:
        self.tracker = OffsetTracker(self.config)

    def correct(
        self, validator: FrameValidator, labels: NDArray[np.uint8], tile: MapTile, fix: GeoPose, stamp: float
    ) -> tuple[GeoPose, LocalizationResult]:
        """(pose to validate at, this frame's correction) for the label image ``labels`` with GPS ``fix``."""
        if self.tracker.stamp is not None and stamp < self.tracker.stamp - 1.0:
            self.reset()  # time went backwards (a bag restarted): the old offset belongs to another drive
        if self._search is None or self._search.validator is not validator:
            self._search = DenseSearch(validator, self.radius)  # the node rebuilt its validator
        search = self._search
        start = self.tracker.apply(fix, tile.frame)
        result = search(validator.bev_frame(labels), tile, start)
        self.tracker.update(result, stamp, tile.frame, fix=fix)
        return self.tracker.apply(fix, tile.frame), result
