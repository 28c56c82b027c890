"""The validator node in its own process against a probe in this one: metrics, overlays, alarms, parameters, STALE.

One node process serves the whole module (checks run in file order, each with
stamps later than the last, so the pose buffer never sees stamps go backwards).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from _node_probe import (
    ANSWER_TIMEOUT_S,
    INPUTS,
    VALIDATION,
    Probe,
    Stamps,
    TownFrames,
    camera_info,
    image_msg,
    node_and_probe,
    status_of,
    to_time,
    values,
)
from mapval_ros.geo import GeoPose, quaternion_to_yaw, yaw_to_quaternion
from mapval_ros.runtime.frame import METRIC_KEYS
from mapval_ros.validation.labels import NAME_TO_ID
from mapval_ros.validation.validator import FrameValidator

SIDEWALK, ROAD = NAME_TO_ID["sidewalk"], NAME_TO_ID["road"]
next_stamp = Stamps()


@pytest.fixture(scope="module")
def town_frames(tmp_path_factory) -> TownFrames:
    """Three frames (conftest's town_frames has one): the metrics check takes each, the alarm check its second."""
    return TownFrames(tmp_path_factory.mktemp("town"), count=3)


@pytest.fixture(scope="module")
def probe(town_frames, tmp_path_factory):
    with node_and_probe(
        town_frames.map_file,
        "alarms.raise_k:=2",
        "alarms.window_n:=3",
        "alarms.clear_m:=2",
        "stale_timeout_s:=0.5",
        "camera_image:=true",
        "overlay_max_hz:=0.0",
        log=tmp_path_factory.mktemp("node") / "node.log",
        name="probe_node_test",
    ) as probe:
        yield probe


def validated(probe: Probe, labels: np.ndarray, pose: GeoPose):
    return probe.send_until_validated(next_stamp, labels, pose)


def test_metrics_on_diagnostics_equal_frame_validator(probe: Probe, town_frames: TownFrames) -> None:
    validator = FrameValidator(town_frames.camera, (512, 256))
    for labels, pose in zip(town_frames.labels, town_frames.poses, strict=True):
        stamp, array = validated(probe, labels, pose)
        status = status_of(array, VALIDATION)
        got = values(status)
        assert status.hardware_id == "camera"
        assert isinstance(status.level, bytes)
        lat, lon = (float(v) for v in got["tile_center"].split(","))
        tile = town_frames.source.tile(lat, lon, 400.0)
        yaw = quaternion_to_yaw(*yaw_to_quaternion(pose.yaw))
        expected = validator.validate(
            labels, tile, GeoPose(pose.lat, pose.lon, math.atan2(math.sin(yaw), math.cos(yaw)))
        )
        m = expected.metrics
        for key in METRIC_KEYS:
            assert float(got[key]) == pytest.approx(getattr(m, key), rel=1e-5, abs=1e-9), key
        assert m.ios > 0.9 and m.iom > 0.9, "the town frames at their true poses agree with the map"
        assert float(got["pose_age_s"]) == 0.0
        assert abs(float(got["latitude"]) - pose.lat) < 1e-7 and abs(float(got["longitude"]) - pose.lon) < 1e-7
        assert float(got["processing_ms"]) > 0 and got["frames_dropped"] == "0"
        inputs = values(status_of(array, INPUTS))
        assert int(inputs["fix_received"]) >= 1 and inputs["fix_rejected"] == "0"


def test_overlays_are_rgb8_with_the_frame_header_and_equal_frame_validator(
    probe: Probe, town_frames: TownFrames
) -> None:
    """The camera overlay is drawn on the camera image of the same stamp, sent at twice the mask's size."""
    camera_rgb = np.random.default_rng(2).integers(0, 256, (512, 1024, 3), dtype=np.uint8)

    def stamps() -> float:  # each try sends its camera image first
        stamp = next_stamp()
        probe.pub_image.publish(image_msg(stamp, camera_rgb, "rgb8"))
        return stamp

    for _ in range(20):
        stamp, array = probe.send_until_validated(stamps, town_frames.labels[0], town_frames.poses[0])
        if "camera_image" not in values(status_of(array, VALIDATION)):  # its camera image had arrived in time
            break
    t = to_time(stamp)
    probe.wait(
        lambda: (
            any(m.header.stamp == t for m in probe.overlays["bev"])
            and any(m.header.stamp == t for m in probe.overlays["camera"])
        ),
        ANSWER_TIMEOUT_S,
        "both overlays of the frame",
    )
    bev = next(m for m in probe.overlays["bev"] if m.header.stamp == t)
    cam = next(m for m in probe.overlays["camera"] if m.header.stamp == t)
    lat, lon = (float(v) for v in values(status_of(array, VALIDATION))["tile_center"].split(","))
    yaw = quaternion_to_yaw(*yaw_to_quaternion(town_frames.poses[0].yaw))
    pose = GeoPose(town_frames.poses[0].lat, town_frames.poses[0].lon, math.atan2(math.sin(yaw), math.cos(yaw)))
    rgb = cv2.resize(camera_rgb, (512, 256), interpolation=cv2.INTER_AREA)
    expected = FrameValidator(town_frames.camera, (512, 256)).validate(
        town_frames.labels[0],
        town_frames.source.tile(lat, lon, 400.0),
        pose,
        overlay=True,
        camera_overlay=True,
        rgb=rgb,
    )
    for msg, image in ((bev, expected.bev_overlay), (cam, expected.camera_overlay)):
        h, w = image.shape[:2]
        assert (msg.encoding, msg.height, msg.width, msg.step, msg.is_bigendian) == ("rgb8", h, w, 3 * w, 0)
        assert msg.header.frame_id == "camera"
        np.testing.assert_array_equal(np.frombuffer(msg.data, np.uint8).reshape(h, w, 3), image)
    assert (cam.height, cam.width) == (256, 512)


def test_overlays_are_throttled_to_overlay_max_hz(probe: Probe, town_frames: TownFrames) -> None:
    def set_rate(value: float) -> None:
        assert probe.set_parameter("overlay_max_hz", value).successful

    set_rate(0.01)  # at most one overlay every 100 s: the frames below come well within that on any machine
    try:
        stamps = [to_time(validated(probe, town_frames.labels[0], town_frames.poses[0])[0]) for _ in range(5)]
    finally:
        set_rate(0.0)
    stamp, _ = validated(probe, town_frames.labels[0], town_frames.poses[0])
    probe.wait(
        lambda: any(m.header.stamp == to_time(stamp) for m in probe.overlays["bev"]),
        ANSWER_TIMEOUT_S,
        "the overlay of a frame after the throttle is off again",
    )
    assert sum(m.header.stamp in stamps for m in probe.overlays["bev"]) <= 1


def test_alarm_raises_after_k_of_n_and_clears_after_m_good(probe: Probe, town_frames: TownFrames) -> None:
    good = town_frames.labels[1]
    bad = np.where(good == SIDEWALK, ROAD, good).astype(np.uint8)  # sidewalks called road: false-positive road
    pose = town_frames.poses[1]
    validated(probe, good, pose)
    levels, messages = [], []
    for labels in (good, bad, good, bad, good, good):  # a frame without its pose in time is sent again
        _, array = validated(probe, labels, pose)
        status = status_of(array, VALIDATION)
        levels.append(status.level)
        messages.append(status.message)
    ok = DiagnosticStatus.OK
    assert levels[:3] == [ok, ok, ok], messages
    assert levels[3] in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR), messages
    assert messages[3].startswith("false-positive road: IoS ") and " < 0." in messages[3]
    assert levels[4] == levels[3] and "clears after 1 more good frame" in messages[4]
    assert levels[5] == ok, messages


def test_parameters_change_at_run_time_and_bad_values_are_rejected(probe: Probe) -> None:
    set_one = probe.set_parameter
    rejected = set_one("alarms.ios_warn", 1.5)
    assert not rejected.successful and "out of range" in rejected.reason
    rejected = set_one("alarms.ios_error", 0.9)
    assert not rejected.successful and rejected.reason == "ios: error threshold 0.9 is above warn threshold 0.85"
    rejected = set_one("label_encoding", "rgb")
    assert not rejected.successful and "label_encoding must be one of" in rejected.reason
    rejected = set_one("map_file", "/elsewhere.osm")
    assert not rejected.successful and "read-only" in rejected.reason
    accepted = set_one("alarms.ios_warn", 0.9)
    assert accepted.successful
    answer = probe.parameter_answer(lambda c: c.get_parameters(["alarms.ios_warn", "alarms.ios_error"]), "reading them")
    assert [v.double_value for v in answer.values] == [0.9, 0.7]
    assert set_one("alarms.ios_warn", 0.85).successful


def test_camera_parameters_apply_at_run_time(probe: Probe, town_frames: TownFrames) -> None:
    def set_pitch(value: float) -> None:
        assert probe.set_parameter("camera.pitch", value).successful

    _, array = validated(probe, town_frames.labels[0], town_frames.poses[0])
    before = float(values(status_of(array, VALIDATION))["dice"])
    set_pitch(0.09)  # the frames were rendered at 0.038: a wrong pitch misplaces the road in the BEV
    try:
        _, array = validated(probe, town_frames.labels[0], town_frames.poses[0])
        tilted = float(values(status_of(array, VALIDATION))["dice"])
    finally:
        set_pitch(0.038)
    _, array = validated(probe, town_frames.labels[0], town_frames.poses[0])
    assert tilted < before - 0.05
    assert float(values(status_of(array, VALIDATION))["dice"]) == before


def test_frame_without_a_pose_says_why(probe: Probe, town_frames: TownFrames) -> None:
    validated(probe, town_frames.labels[0], town_frames.poses[0])  # the node has its camera_info and poses
    stamp = next_stamp() + 50.0  # no fix or heading near this stamp
    probe.pub_info.publish(camera_info())
    probe.pub_seg.publish(image_msg(stamp, town_frames.labels[0]))
    status = status_of(probe.diagnostic_at(stamp), VALIDATION)
    assert status.level == DiagnosticStatus.WARN
    assert status.message.startswith("no pose for the frame: GPS fix and heading: nearest is ")
    assert "max_pose_age 0.3 s" in status.message and "ios" not in values(status)


def test_statuses_go_stale_at_1hz_when_frames_stop(probe: Probe, town_frames: TownFrames) -> None:
    validated(probe, town_frames.labels[0], town_frames.poses[0])
    start = len(probe.diagnostics)
    probe.wait(
        lambda: sum(status_of(d, VALIDATION).level == DiagnosticStatus.STALE for d in probe.diagnostics[start:]) >= 2,
        ANSWER_TIMEOUT_S,
        "two STALE republishes",
    )
    stale = [d for d in probe.diagnostics[start:] if status_of(d, VALIDATION).level == DiagnosticStatus.STALE]
    status = status_of(stale[-1], VALIDATION)
    assert status.message.startswith("no segmentation for ") and "/probe/segmentation" in status.message
    assert "ios" in values(status), "the last values are republished with the STALE level"
    assert status_of(stale[-1], INPUTS).level == DiagnosticStatus.STALE
    gap = (
        stale[-1].header.stamp.sec
        + 1e-9 * stale[-1].header.stamp.nanosec
        - stale[-2].header.stamp.sec
        - 1e-9 * stale[-2].header.stamp.nanosec
    )
    assert gap > 0.9  # once a second, not more often; how much later the next comes depends on the machine


def test_a_best_effort_publisher_is_reported_as_incompatible(probe: Probe) -> None:
    best_effort = probe.node.create_publisher(
        Image, "/probe/segmentation", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    try:

        def reported() -> bool:
            return any(
                "incompatible" in values(status_of(d, INPUTS)).get("segmentation_last_error", "")
                for d in probe.diagnostics[-3:]
            )

        probe.wait(reported, ANSWER_TIMEOUT_S, "the inputs status to report the incompatible publisher")
        error = next(
            values(status_of(d, INPUTS))["segmentation_last_error"]
            for d in reversed(probe.diagnostics)
            if "incompatible" in values(status_of(d, INPUTS)).get("segmentation_last_error", "")
        )
        assert error == (
            "a publisher's QoS is incompatible (RELIABILITY); this subscription is reliable; "
            "set qos.reliability:=best_effort to accept best-effort publishers"
        )
        assert best_effort.get_subscription_count() == 0
    finally:
        probe.node.destroy_publisher(best_effort)
