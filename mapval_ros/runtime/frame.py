"""One frame through the core validator, with the camera and validator built once and reused (no ROS).

Building a :class:`~mapval_ros.validation.validator.FrameValidator` precomputes the
image→BEV remap tables (far more than a frame's work); the node rebuilds it only when
something it depends on changes: the camera_info intrinsics or size, the mask
size, the extrinsic parameters, the occluder set. Everything else per frame is
the validator's hot path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..errors import CalibrationError
from ..geo import GeoPose
from ..localize.result import LocalizationResult
from ..localize.tracker import OffsetTracker, SelfCorrection
from ..map.tile import MapTile
from ..validation.attribution import Attribution
from ..validation.bev import BevGrid
from ..validation.camera import CameraModel
from ..validation.metrics import Metrics
from ..validation.roi import Roi
from ..validation.validator import FrameValidator
from .alarms import Level
from .pose_buffer import PoseMatch
from .settings import Settings

#: Relative aspect-ratio difference up to which a mask is taken as a resize of the calibrated image.
_ASPECT_TOLERANCE = 0.01
METRIC_KEYS = ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2", "visible_area_m2")


@dataclass(frozen=True)
class Correction:
    """``correction: self``: this frame's search, and the tracker that moved the pose on with it."""

    search: LocalizationResult
    tracker: OffsetTracker


@dataclass(frozen=True)
class FrameOutcome:
    """What one validated frame gives the node to publish."""

    metrics: dict[str, float]
    note: str
    pose: GeoPose
    tile: MapTile
    pose_age_s: float
    interpolated: bool
    validate_ms: float
    overlay: np.ndarray | None
    camera_overlay: np.ndarray | None
    #: The map roads the frame's errors are on; None when nothing asked for them (see :meth:`FrameProcessor.validate`).
    attribution: Attribution | None
    #: With ``correction: self`` (``pose`` is then the tracked pose, not the fix).
    correction: Correction | None = None
    #: All the frame's counts and areas (``metrics`` holds the ones the node publishes).
    scores: Metrics | None = None

    def alarm_places(self) -> dict[str, str]:
        """Per alarm metric, where most of its error is ("on Wilhelminenstraße (way 4312, 21 m²)"): IoS is hurt by
        false positives, IoM by false negatives, dice by both."""
        a = self.attribution
        if a is None:
            return {}
        worst = {"ios": (a.worst_fp, "fp_m2"), "iom": (a.worst_fn, "fn_m2"), "dice": (a.worst, "total_m2")}
        return {metric: road.place(getattr(road, area)) for metric, (road, area) in worst.items() if road is not None}


def camera_from_info(
    k: Sequence[float], width: int, height: int, extrinsic: dict[str, float], mask_size: tuple[int, int]
) -> CameraModel:
    """The camera of a mask of ``mask_size`` (w, h) from a CameraInfo's K, size and the extrinsic parameters.

    A mask at another resolution than camera_info (a network at 1024×512 on a 2048×1024
    camera) scales the intrinsics; a mask of another aspect ratio cannot be the same
    camera and raises :class:`CalibrationError`.
    """
    k = [float(v) for v in k]
    if len(k) != 9 or not all(math.isfinite(v) for v in k):
        raise CalibrationError(f"camera_info K must be 9 finite numbers, got {k}")
    if width <= 0 or height <= 0:
        raise CalibrationError(f"camera_info image size {width}x{height} is empty")
    if k[1] != 0.0 or k[3] != 0.0 or k[6] != 0.0 or k[7] != 0.0 or k[8] != 1.0:
        raise CalibrationError(f"camera_info K {k} is not a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1]")
    mask_w, mask_h = mask_size
    if abs((mask_w / mask_h) / (width / height) - 1.0) > _ASPECT_TOLERANCE:
        raise CalibrationError(f"mask {mask_w}x{mask_h} is not a resize of the {width}x{height} camera_info image")
    camera = CameraModel.from_json(
        {"extrinsic": extrinsic, "intrinsic": {"fx": k[0], "fy": k[4], "u0": k[2], "v0": k[5]}}, (width, height)
    )
    return camera if (width, height) == (mask_w, mask_h) else camera.scaled(mask_w, mask_h)


class CameraInfoLike(Protocol):
    """What the camera takes from a ``sensor_msgs/CameraInfo`` (this layer imports no message package)."""

    k: Sequence[float]
    width: int
    height: int


class FrameProcessor:
    """Caches the camera and the validator for the node's worker thread."""

    def __init__(self, settings: Settings) -> None:
        self.correction: SelfCorrection | None = None
        self.configure(settings)
        self._camera_key: tuple[object, ...] | None = None
        self._camera: CameraModel | None = None
        self._validator_key: tuple[object, ...] | None = None
        self._validator: FrameValidator | None = None
        self.validators_built = 0

    def configure(self, settings: Settings) -> None:
        """New settings; the caches notice changed inputs by their keys."""
        s = settings
        self.grid = BevGrid(s["bev.x_min"], s["bev.x_max"], s["bev.half_width"], s["bev.cell"])
        self.extrinsic = s.camera_extrinsic()
        self.occluders = s["occluders"]
        self.edge_tolerance = s["edge_tolerance"]
        self.alarms = s.alarms
        self.roi_spec = (s["roi.top"], s["roi.bottom"], s["roi.mask_file"])
        if s["correction"] != "self":
            self.correction = None
        elif self.correction is None or self.correction.radius != s["correction_radius_m"]:
            self.correction = SelfCorrection(s["correction_radius_m"])

    def camera_for(self, info: CameraInfoLike, settings: Settings, mask_size: tuple[int, int]) -> CameraModel:
        key = (tuple(info.k), info.width, info.height, tuple(self.extrinsic.items()), mask_size)
        camera = self._camera
        if key != self._camera_key or camera is None:
            camera = self._camera = camera_from_info(info.k, info.width, info.height, self.extrinsic, mask_size)
            self._camera_key = key
        return camera

    def _roi(self, mask_size: tuple[int, int]) -> Roi | None:
        top, bottom, mask_file = self.roi_spec
        roi = Roi.from_mask(Path(mask_file)) if mask_file else None
        if (top, bottom) == (0.0, 1.0):
            return roi
        width, height = mask_size
        rows = Roi.from_rows(mask_size, int(round(top * height)), int(round(bottom * height)))
        return rows if roi is None else Roi(rows.mask & roi.resized(width, height))

    def validator_for(self, camera: CameraModel, mask_size: tuple[int, int]) -> FrameValidator:
        key = (camera, mask_size, self.grid, self.occluders, self.edge_tolerance, self.roi_spec)
        validator = self._validator
        if key != self._validator_key or validator is None:
            validator = self._validator = FrameValidator(
                camera,
                mask_size,
                grid=self.grid,
                roi=self._roi(mask_size),
                occluders=self.occluders,
                edge_tolerance=self.edge_tolerance,
            )
            self._validator_key = key
            self.validators_built += 1
        return validator

    def validate(
        self,
        camera: CameraModel,
        labels: np.ndarray,
        tile: MapTile,
        match: PoseMatch,
        overlay: bool,
        camera_overlay: bool,
        rgb: np.ndarray | None = None,
        stamp: float = 0.0,
    ) -> FrameOutcome:
        """Validate at the frame's pose, or with ``correction: self`` at the tracked pose (``stamp`` moves it on).

        The roads the errors are on are named only when something will say them: a metric below its
        warn threshold (the alarm message says where), or the BEV overlay (which labels them). A good
        frame, the usual one, costs the plain validation alone.
        """
        mask_size = (labels.shape[1], labels.shape[0])
        validator = self.validator_for(camera, mask_size)
        pose, correction = match.pose, None
        assert pose is not None  # only a frame with a matched pose reaches validation
        corrector = self.correction  # read once: a parameter change may replace it meanwhile
        if corrector is not None:
            pose, search = corrector.correct(validator, labels, tile, pose, stamp)
            correction = Correction(search, corrector.tracker)
        start = time.perf_counter()
        result = validator.validate(
            labels, tile, pose, overlay=overlay, camera_overlay=camera_overlay, rgb=rgb, attribution=overlay
        )
        roads = result.attribution
        if roads is None and any(a.level_of(getattr(result.metrics, a.metric)) != Level.OK for a in self.alarms):
            roads = validator.attribute(tile, pose, result.errors)
        validate_ms = 1e3 * (time.perf_counter() - start)
        metrics = {key: float(getattr(result.metrics, key)) for key in METRIC_KEYS}
        return FrameOutcome(
            metrics,
            result.metrics.note,
            pose,
            tile,
            match.age_s,
            match.interpolated,
            validate_ms,
            result.bev_overlay,
            result.camera_overlay,
            roads,
            correction,
            result.metrics,
        )
