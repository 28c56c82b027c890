"""The validator's statuses assembled without ROS, with diagnostic_updater's conventions."""

from __future__ import annotations

import math

from _waiting import TIMEOUT_S
from mapval_ros.errors import MapError
from mapval_ros.runtime.alarms import Level
from mapval_ros.runtime.inputs import InputMonitor
from mapval_ros.runtime.pose_buffer import PoseBuffer
from mapval_ros.runtime.settings import NODE_NAME
from mapval_ros.runtime.status import (
    INPUTS_TASK,
    UNKNOWN_LABELS_WARN_SHARE,
    VALIDATION_TASK,
    StatusBuilder,
    add_label_check,
    format_value,
    inputs_status,
    stale_reason,
    stale_status,
    status_name,
)
from mapval_ros.runtime.tile_holder import TileHolder


def test_values_are_written_as_diagnostic_updater_writes_them():
    assert [format_value(v) for v in (True, False, 0.1234567, math.nan, 3, "x")] == [
        "True",
        "False",
        "0.123457",
        "nan",
        "3",
        "x",
    ]
    assert status_name(NODE_NAME, VALIDATION_TASK) == "mapval_validator: road validation"


def test_merge_summary_raises_the_level_and_joins_the_messages():
    status = StatusBuilder("n: t", "camera")
    status.summary(Level.OK, "fine")
    status.merge_summary(Level.WARN, "pose old")
    status.merge_summary(Level.OK, "")
    assert (status.level, status.message) == (Level.WARN, "fine; pose old")
    status.merge_summary(Level.OK, "note")
    assert (status.level, status.message) == (Level.WARN, "fine; pose old; note")


def test_stale_status_keeps_the_last_frame_values_with_the_current_drop_count():
    last = StatusBuilder("n: road validation", "camera")
    last.add("ios", 0.9)
    last.add("frames_dropped", 1)
    stale = stale_status(last.name, last, "no segmentation for 2.0 s", frames_dropped=4)
    assert (stale.level, stale.message, stale.hardware_id) == (Level.STALE, "no segmentation for 2.0 s", "camera")
    assert stale.values == [("ios", "0.9"), ("frames_dropped", "4")]
    assert stale_status(last.name, None, "none yet", 0).values == [("frames_dropped", "0")]


def test_stale_reason_is_said_once_frames_stop_and_names_a_missing_map():
    assert stale_reason(0.5, 2.0, "/seg", "") is None  # frames arrive: each one has its own status
    assert stale_reason(2.0, 2.0, "/seg", "") == "no segmentation for 2.0 s on /seg"
    assert stale_reason(math.inf, 2.0, "/seg", "") == "no segmentation received on /seg"
    assert stale_reason(math.inf, 2.0, "/seg", "x.osm: no such file") == (
        "no segmentation received on /seg; no map: x.osm: no such file"
    )


def _no_map():
    raise MapError("parameter map_file is empty")


def test_inputs_status_names_silent_inputs_and_the_missing_map():
    inputs = InputMonitor({"segmentation": "/seg", "fix": "/fix"})
    inputs.arrived("fix")
    tiles = TileHolder(_no_map, 300.0, 60.0, 50.0)
    try:
        assert tiles.wait_idle(TIMEOUT_S)  # the loader thread has tried to open the map
        status = inputs_status(
            status_name(NODE_NAME, INPUTS_TASK), "camera", inputs, 1.0, PoseBuffer(), tiles, map_file=""
        )
    finally:
        tiles.close()
    assert status.level == Level.STALE  # STALE ranks above ERROR, as in diagnostic_msgs
    assert status.message == "no message on /seg; no map: parameter map_file is empty"
    values = dict(status.values)
    assert values["fix_received"] == "1" and values["segmentation_received"] == "0"
    assert (values["pose_resets"], values["pose_jumps"], values["map_file"]) == ("0", "0", "")


def test_unknown_label_values_are_counted_and_warned_of_from_one_percent() -> None:
    assert UNKNOWN_LABELS_WARN_SHARE == 0.01
    below = StatusBuilder("n: road validation", "camera")
    add_label_check(below, 99, 10_000, "labelIds")
    assert (below.level, below.message, below.values) == (Level.OK, "", [("label_pixels_unknown", "99")])
    at = StatusBuilder("n: road validation", "camera")
    add_label_check(at, 100, 10_000, "color")
    assert at.level == Level.WARN
    assert at.message == "1.0 % of the mask's pixels are no color label (read as unlabeled)"
    empty = StatusBuilder("n: road validation", "camera")
    add_label_check(empty, 0, 0, "trainIds")
    assert empty.level == Level.OK
