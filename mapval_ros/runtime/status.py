"""The validator's two statuses, assembled the way ``diagnostic_updater`` does, without ROS.

The conventions kept from diagnostic_updater's ``DiagnosticStatusWrapper``:
the status name is ``"<node name>: <task>"``; ``hardware_id`` names the device the
status is about; values are key/value strings; ``summary`` sets level and
message, ``merge_summary`` raises the level and joins the messages with "; ".
:mod:`mapval_ros.node.diagnostics` turns a :class:`StatusBuilder` into the
``diagnostic_msgs`` message.

Each validated frame gives ``<node>: road validation`` (:func:`add_frame_values`,
:func:`add_correction_values`, :func:`add_counters`); every status goes out with
``<node>: inputs`` (:func:`inputs_status`).
"""

from __future__ import annotations

import math

from ..localize.result import LocalizationResult
from ..localize.tracker import OffsetTracker
from ..validation.metrics import metrics_text
from .alarms import AlarmReport, Level
from .frame import METRIC_KEYS, FrameOutcome
from .inputs import InputMonitor
from .pose_buffer import PoseBuffer
from .tile_holder import TileHolder

#: The tasks of the node's two statuses (``"<node name>: <task>"``).
VALIDATION_TASK = "road validation"
INPUTS_TASK = "inputs"


def status_name(node_name: str, task: str) -> str:
    """``"<node name>: <task>"``, diagnostic_updater's status name (with the node's name as it runs)."""
    return f"{node_name}: {task}"


def format_value(value: object) -> str:
    """A value as diagnostic_updater writes it: floats to 6 significant digits, NaN as ``nan``."""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class StatusBuilder:
    """A mutable status (diagnostic_updater's DiagnosticStatusWrapper): summary, merge, key/values."""

    def __init__(self, name: str, hardware_id: str = "") -> None:
        self.name = name
        self.hardware_id = hardware_id
        self.level = Level.OK
        self.message = ""
        self.values: list[tuple[str, str]] = []

    def summary(self, level: Level, message: str) -> None:
        self.level = Level(level)
        self.message = message

    def merge_summary(self, level: Level, message: str) -> None:
        """Raise the level to ``level`` if higher and append the message (diagnostic_updater's mergeSummary)."""
        level = Level(level)
        if level > self.level:
            self.level = level
        if message:
            self.message = f"{self.message}; {message}" if self.message else message

    def add(self, key: str, value: object) -> None:
        self.values.append((key, format_value(value)))


#: From this share of a mask's pixels that are no label of its encoding, the frame's status is WARN: the mask
#: is of another label set or encoding, or was resized with interpolation or compressed lossily.
UNKNOWN_LABELS_WARN_SHARE = 0.01


def add_label_check(status: StatusBuilder, unknown: int, pixels: int, encoding: str) -> None:
    """``label_pixels_unknown``: the mask's pixels that were no label of ``encoding`` (validated as unlabeled),
    and WARN from :data:`UNKNOWN_LABELS_WARN_SHARE` of the mask on."""
    status.add("label_pixels_unknown", unknown)
    if pixels and unknown >= UNKNOWN_LABELS_WARN_SHARE * pixels:
        status.merge_summary(
            Level.WARN,
            f"{100.0 * unknown / pixels:.1f} % of the mask's pixels are no {encoding} label (read as unlabeled)",
        )


def add_frame_values(
    status: StatusBuilder, outcome: FrameOutcome, report: AlarmReport, alarms_raised: int, processing_ms: float
) -> None:
    """A validated frame: the alarm level (or the metrics) as summary, the metrics, its pose and timing.

    What ``status`` already says (:func:`add_label_check`'s warning) is kept, after the frame's own summary."""
    earlier = (status.level, status.message)
    if report.level != Level.OK:
        status.summary(report.level, report.message)
    else:
        m = outcome.metrics
        status.summary(Level.OK, metrics_text(m["ios"], m["iom"], m["dice"]))
    if outcome.note:
        status.merge_summary(Level.OK, outcome.note)
    if earlier[1]:
        status.merge_summary(*earlier)
    for key in METRIC_KEYS:
        status.add(key, float(outcome.metrics[key]))
    roads = outcome.attribution  # named only on a frame that calls for it: the keys are there when they were
    for kind, road in (("fn", roads.worst_fn), ("fp", roads.worst_fp)) if roads is not None else ():
        status.add(f"worst_{kind}_way", "" if road is None or road.off_map else road.way_id)
        status.add(f"worst_{kind}_name", "" if road is None else road.label if road.off_map else road.name)
        status.add(f"worst_{kind}_m2", 0.0 if road is None else getattr(road, f"{kind}_m2"))
    status.add("pose_age_s", outcome.pose_age_s)
    status.add("processing_ms", processing_ms)
    status.add("validate_ms", outcome.validate_ms)
    # Degrees to 1e-8 (about 1 mm): diagnostic_updater's 6 significant digits would be 11 m.
    status.add("latitude", f"{outcome.pose.lat:.8f}")
    status.add("longitude", f"{outcome.pose.lon:.8f}")
    status.add("yaw_rad", outcome.pose.yaw)
    status.add("pose_interpolated", outcome.interpolated)
    status.add("alarm_level", report.level.name)
    status.add("alarms_raised", alarms_raised)


def add_correction_values(status: StatusBuilder, tracker: OffsetTracker, result: LocalizationResult) -> None:
    """``correction: self``: the tracker's state and this frame's search time."""
    status.add("correction_accepted", tracker.accepted)
    status.add("correction_rejected", tracker.rejected)
    status.add("correction_last", tracker.last_reason)
    status.add("correction_offset_east_m", float(tracker.offset[0]))
    status.add("correction_offset_north_m", float(tracker.offset[1]))
    status.add("correction_offset_yaw_rad", tracker.yaw_offset)
    status.add("correction_ms", 1e3 * result.time_s)


def add_counters(
    status: StatusBuilder,
    frames_processed: int,
    frames_validated: int,
    frames_dropped: int,
    poses: PoseBuffer,
    tiles: TileHolder,
    outcome: FrameOutcome | None,
    latency_ms: float,
) -> None:
    """Every frame's status, validated or not: the counters, the tile it was validated on, its latency."""
    status.add("frames_processed", frames_processed)
    status.add("frames_validated", frames_validated)
    status.add("frames_dropped", frames_dropped)
    status.add("pose_waits", poses.waits)
    status.add("pose_wait_total_s", poses.wait_seconds)
    status.add("tile_loads", tiles.loads)
    status.add("tile_waits", tiles.waits)
    status.add("tile_wait_total_s", tiles.wait_seconds)
    tile = outcome.tile if outcome is not None else tiles.tile
    if tile is not None:  # the tile this frame was validated on (a newer one may have arrived since)
        status.add("tile_center", f"{tile.center_lat!r},{tile.center_lon!r}")
    status.add("latency_ms", latency_ms)


def inputs_status(
    name: str,
    frame_id: str,
    inputs: InputMonitor,
    stale_timeout_s: float,
    poses: PoseBuffer,
    tiles: TileHolder,
    map_file: str,
) -> StatusBuilder:
    """``<node>: inputs``: STALE naming every input that stopped, rates and ages, pose resets, the map."""
    status = StatusBuilder(name, frame_id)
    stale = inputs.stale(stale_timeout_s)
    if stale:
        status.summary(Level.STALE, "; ".join(stale))
    else:
        status.summary(Level.OK, "all inputs arriving")
    for key, value in inputs.values():
        status.add(key, value)
    status.add("pose_resets", poses.resets)
    status.add("pose_jumps", poses.jumps)
    status.add("map_file", map_file)
    if tiles.map_error:
        status.merge_summary(Level.ERROR, f"no map: {tiles.map_error}")
    return status


def stale_status(name: str, last: StatusBuilder | None, reason: str, frames_dropped: int) -> StatusBuilder:
    """``<node>: road validation`` while no frames come: STALE with ``reason``, the last frame's values kept."""
    status = StatusBuilder(name, last.hardware_id if last else "")
    status.summary(Level.STALE, reason)
    if last is not None:
        status.values = [kv for kv in last.values if kv[0] != "frames_dropped"]
    status.add("frames_dropped", frames_dropped)
    return status


def stale_reason(segmentation_age_s: float, timeout_s: float, topic: str, map_error: str) -> str | None:
    """Why ``<node>: road validation`` is STALE, or None while frames still arrive (each one gets its status).

    ``segmentation_age_s`` is infinite before the first frame; ``map_error`` (empty if none) is said too, as it
    would be the first thing a frame reported.
    """
    if not math.isinf(segmentation_age_s) and segmentation_age_s < timeout_s:
        return None
    if math.isinf(segmentation_age_s):
        reason = f"no segmentation received on {topic}"
    else:
        reason = f"no segmentation for {segmentation_age_s:.1f} s on {topic}"
    return f"{reason}; no map: {map_error}" if map_error else reason
