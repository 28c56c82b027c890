"""The node's ``correction: self``: frames validated at the tracked pose, published on ``~/corrected_fix``."""

from __future__ import annotations

import math
import threading

from sensor_msgs.msg import NavSatFix

from _node_probe import ANSWER_TIMEOUT_S, VALIDATION, Stamps, TownFrames, node_and_probe, status_of, values
from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.validation.validator import FrameValidator

next_stamp = Stamps()
BIAS_EAST, BIAS_NORTH = 2.0, -1.5


def _seconds(msg: NavSatFix) -> float:
    return round(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, 3)


def _biased(pose: GeoPose) -> GeoPose:
    frame = LocalFrame(pose.lat, pose.lon)
    lat, lon = frame.to_geodetic(BIAS_EAST, BIAS_NORTH)
    return GeoPose(float(lat), float(lon), pose.yaw + math.radians(1.0))


def test_self_correction_validates_at_the_tracked_pose(tmp_path) -> None:
    town_frames = TownFrames(tmp_path, count=3, size=(1024, 512))
    fixes: list[NavSatFix] = []
    lock = threading.Lock()

    def on_fix(msg: NavSatFix) -> None:
        with lock:
            fixes.append(msg)

    with node_and_probe(
        town_frames.map_file, "correction:=self", log=tmp_path / "node.log", name="probe_correction"
    ) as probe:
        corrected = probe.node.create_subscription(NavSatFix, "/mapval_validator/corrected_fix", on_fix, 10)
        probe.wait(lambda: corrected.get_publisher_count() > 0, ANSWER_TIMEOUT_S, "the corrected fix topic to match")
        probe.send_until_validated(next_stamp, town_frames.labels[0], _biased(town_frames.poses[0]))
        last = None
        for _ in range(2):
            for labels, pose in zip(town_frames.labels, town_frames.poses, strict=True):
                stamp = next_stamp()
                last = (stamp, values(status_of(probe.send_frame(stamp, labels, _biased(pose)), VALIDATION)), pose)
        stamp, got, true = last
        assert int(got["correction_accepted"]) >= 3, got.get("correction_last")
        assert float(got["correction_offset_east_m"]) < -1.0  # learnt against the bias
        probe.wait(
            lambda: any(_seconds(f) == stamp for f in fixes), ANSWER_TIMEOUT_S, "the corrected fix of the last frame"
        )
        with lock:
            fix = next(f for f in fixes if _seconds(f) == stamp)
        assert fix.header.frame_id == "base_link" and math.isnan(fix.altitude)
        assert fix.position_covariance[0] > 0.0
        assert fix.position_covariance_type == NavSatFix.COVARIANCE_TYPE_APPROXIMATED
        # Validated at the tracked pose: across the road it is back on the true pose, and the dice shows it.
        frame = LocalFrame(true.lat, true.lon)
        x, y = (float(v) for v in frame.to_local(fix.latitude, fix.longitude))
        assert abs(-math.sin(true.yaw) * x + math.cos(true.yaw) * y) < 0.3, (x, y)
        validator = FrameValidator(town_frames.camera, (1024, 512))
        tile = town_frames.source.tile(true.lat, true.lon, 200.0)
        at_fix = validator.validate(town_frames.labels[-1], tile, _biased(true)).metrics.dice
        assert float(got["dice"]) > 0.95 > at_fix
