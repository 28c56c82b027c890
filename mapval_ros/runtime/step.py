"""One segmentation frame through the runtime: its labels, camera, pose, tile, metrics and alarms (no ROS).

The node's worker and ``mapval validate --bag`` call these same two functions per
frame, so a recorded drive gets the node's answers: :func:`frame_outcome` gives the
validated frame or puts the reason there is none into the frame's status (in the
order the node checks: labels, map, camera_info, pose, tile); :func:`judge` feeds the
alarms and fills the status as the node publishes it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import MapvalError
from .alarms import AlarmReport, AlarmTracker, Level
from .frame import CameraInfoLike, FrameOutcome, FrameProcessor
from .inputs import InputMonitor
from .locate import frame_pose, frame_tile
from .pose_buffer import PoseBuffer
from .reading import frame_labels
from .settings import Settings
from .status import StatusBuilder, add_frame_values
from .tile_holder import TileHolder


@dataclass(frozen=True)
class Overlays:
    """Which overlays to draw for a frame, and the camera image (RGB at the mask's size) under the camera one."""

    bev: bool = False
    camera: bool = False
    rgb: np.ndarray | None = None


@dataclass(frozen=True)
class FrameInputs:
    """What a frame is validated with besides its own message: the runtime's state and the last camera_info."""

    settings: Settings
    processor: FrameProcessor
    poses: PoseBuffer
    tiles: TileHolder
    inputs: InputMonitor
    camera_info: CameraInfoLike | None
    camera_info_topic: str


def frame_outcome(
    msg: Any,
    stamp: float,
    given: FrameInputs,
    status: StatusBuilder,
    overlays: Callable[[tuple[int, int]], Overlays],
) -> FrameOutcome | None:
    """The outcome of the segmentation ``msg`` stamped ``stamp`` (s), or None after putting the reason into
    ``status``. ``overlays`` is asked, with the mask size (w, h), only for a frame that has its pose and tile (what
    is drawn may depend on when it was last drawn)."""
    settings = given.settings
    labels = frame_labels(msg, settings["label_encoding"], given.inputs, status)
    if labels is None:
        return None
    if given.tiles.map_error:  # nothing can be validated; say that first, whatever else is missing
        status.summary(Level.ERROR, f"no map: {given.tiles.map_error}")
        return None
    info = given.camera_info
    if info is None:
        status.summary(Level.WARN, f"no camera_info received on {given.camera_info_topic}")
        return None
    try:
        camera = given.processor.camera_for(info, settings, (labels.shape[1], labels.shape[0]))
    except MapvalError as exc:
        given.inputs.reject("camera_info", str(exc))
        status.summary(Level.ERROR, f"camera_info unusable: {exc}")
        return None
    match = frame_pose(given.poses, given.inputs, stamp, settings, status)
    tile = frame_tile(given.tiles, match, settings, status) if match is not None else None
    if match is None or tile is None:
        return None
    wanted = overlays((labels.shape[1], labels.shape[0]))
    try:
        return given.processor.validate(camera, labels, tile, match, wanted.bev, wanted.camera, wanted.rgb, stamp)
    except MapvalError as exc:
        status.summary(Level.ERROR, f"validation failed: {exc}")
        return None


def judge(outcome: FrameOutcome, alarms: AlarmTracker, status: StatusBuilder, processing_ms: float) -> AlarmReport:
    """Feed a validated frame to the alarms and put its values into ``status``; the alarm state after it."""
    report = alarms.update(outcome.metrics, outcome.alarm_places())
    add_frame_values(status, outcome, report, alarms.raised_count, processing_ms)
    return report
