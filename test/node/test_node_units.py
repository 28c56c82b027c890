"""The node's pieces without a running node: the frame queue, fix and heading checks, camera from camera_info."""

from __future__ import annotations

import math
import threading

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from mapval_ros.errors import CalibrationError
from mapval_ros.geo import yaw_to_quaternion
from mapval_ros.node.diagnostics import ArrayWriter, values_of
from mapval_ros.runtime.alarms import Level
from mapval_ros.runtime.frame import camera_from_info
from mapval_ros.runtime.mailbox import Mailbox
from mapval_ros.runtime.reading import fix_problem, heading_yaw
from mapval_ros.runtime.status import StatusBuilder
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION

INTRINSIC = EXAMPLE_CALIBRATION["intrinsic"]
K = [INTRINSIC["fx"], 0.0, INTRINSIC["u0"], 0.0, INTRINSIC["fy"], INTRINSIC["v0"], 0.0, 0.0, 1.0]
EXTRINSIC = {k: v for k, v in EXAMPLE_CALIBRATION["extrinsic"].items() if k != "baseline"}


def test_mailbox_latest_wins_and_counts_drops() -> None:
    box = Mailbox(1)
    for i in range(5):
        box.put(i)
    assert box.take(0.0) == 4 and box.dropped == 4
    assert box.take(0.0) is None
    box = Mailbox(2)
    for i in range(5):
        box.put(i)
    assert (box.take(0.0), box.take(0.0), box.dropped) == (3, 4, 3)


def test_mailbox_take_wakes_on_put_and_on_close() -> None:
    box = Mailbox(2)
    got = []
    reader = threading.Thread(target=lambda: got.append(box.take(10.0)))
    reader.start()
    box.put("frame")
    reader.join(5)
    assert got == ["frame"]
    reader = threading.Thread(target=lambda: got.append(box.take(10.0)))
    reader.start()
    box.close()
    reader.join(5)
    assert not reader.is_alive() and got[-1] is None


def fix(lat: float, lon: float, status: int = NavSatStatus.STATUS_FIX) -> NavSatFix:
    msg = NavSatFix(latitude=lat, longitude=lon)
    msg.status.status = status
    return msg


def _as_message(stamp: Time, statuses: list[StatusBuilder]) -> DiagnosticArray:
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [
        DiagnosticStatus(
            level={Level.OK: DiagnosticStatus.OK, Level.WARN: DiagnosticStatus.WARN}[s.level],
            name=s.name,
            message=s.message,
            hardware_id=s.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in s.values],
        )
        for s in statuses
    ]
    return array


def test_diagnostics_are_serialised_as_rclpy_serialises_the_message() -> None:
    writer = ArrayWriter()
    frames = []
    for frame in (1, 2):  # the second frame's strings come from the writer's store
        validation = StatusBuilder("mapval_validator: road validation", "camera")
        validation.summary(Level.WARN, "false-positive road: IoS 0.62 < 0.85, mostly on Wilhelminenstraße (21 m²)")
        for key, value in (("frames_processed", frame), ("ios", 0.62), ("worst_fp_name", ""), ("frame_name", "a\x00b")):
            validation.add(key, value)
        inputs = StatusBuilder("mapval_validator: inputs", "")
        for i in range(frame + 5):  # strings of every length modulo 4
            inputs.add("k" * i, "v" * (frame + i))
        frames.append((Time(sec=1_700_000_000 + frame, nanosec=999_999_999), [validation, inputs]))
    frames.append((Time(sec=-1, nanosec=0), []))
    for stamp, statuses in frames:
        data, expected = writer.array(stamp, statuses), serialize_message(_as_message(stamp, statuses))
        # rclpy leaves the padding bytes uninitialised: the same length, and the same message read back.
        assert len(data) == len(expected)
        assert deserialize_message(data, DiagnosticArray) == deserialize_message(expected, DiagnosticArray)
    assert values_of(deserialize_message(writer.array(*frames[0]), DiagnosticArray).status[0])["frame_name"] == "a"


def test_fix_checks() -> None:
    assert fix_problem(fix(49.87, 8.65)) == ""
    assert fix_problem(fix(49.87, 8.65, NavSatStatus.STATUS_GBAS_FIX)) == ""
    assert fix_problem(fix(49.87, 8.65, NavSatStatus.STATUS_NO_FIX)) == "status NO_FIX: no position"
    assert fix_problem(fix(math.nan, 8.65)).startswith("non-finite position")
    assert fix_problem(fix(49.87, -math.inf)).startswith("non-finite position")
    assert fix_problem(fix(-90.5, 8.65)).startswith("position out of range")


def imu(q: tuple[float, float, float, float], covariance0: float = 0.0) -> Imu:
    msg = Imu()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
    msg.orientation_covariance[0] = covariance0
    return msg


def test_heading_checks_hand_worked() -> None:
    # REP-103: yaw 90 degrees = facing north; quaternion (0, 0, sin 45°, cos 45°)
    assert heading_yaw(imu((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))) == pytest.approx(math.pi / 2)
    assert heading_yaw(imu(yaw_to_quaternion(-2.0))) == pytest.approx(-2.0)
    assert heading_yaw(imu((0.0, 0.0, 0.0, 1.004))) == pytest.approx(0.0)  # float32-level norm error is fine
    with pytest.raises(ValueError, match="has no orientation"):
        heading_yaw(imu((0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="norm 2, not 1"):
        heading_yaw(imu((0.0, 0.0, 0.0, 2.0)))
    with pytest.raises(ValueError, match="carries no orientation"):
        heading_yaw(imu((0.0, 0.0, 0.0, 1.0), covariance0=-1.0))


def test_camera_from_camera_info_scales_to_the_mask() -> None:
    full = camera_from_info(K, 2048, 1024, EXTRINSIC, (2048, 1024))
    assert (full.fx, full.u0, full.image_size) == (INTRINSIC["fx"], INTRINSIC["u0"], (2048, 1024))
    half = camera_from_info(K, 2048, 1024, EXTRINSIC, (1024, 512))
    assert half.image_size == (1024, 512) and half.fx == pytest.approx(INTRINSIC["fx"] / 2)
    assert half.u0 == pytest.approx((INTRINSIC["u0"] + 0.5) / 2 - 0.5)
    assert (half.x, half.pitch) == (1.7, 0.038)
    with pytest.raises(CalibrationError, match="not a resize"):
        camera_from_info(K, 2048, 1024, EXTRINSIC, (1000, 1000))
    with pytest.raises(CalibrationError, match="9 finite numbers"):
        camera_from_info(K[:8], 2048, 1024, EXTRINSIC, (2048, 1024))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--ros-args", "-p", "nonsense"], "Couldn't parse parameter override rule: '-p nonsense'"),
        (["--ros-args", "-p", "alarms.ios_error:=0.9"], "ios: error threshold 0.9 is above warn threshold 0.85"),
        (["--ros-args", "-p", "alarms.ios_warn:=2.0"], "Parameter alarms.ios_warn out of range Min: 0.0, Max: 1.0"),
        (["--ros-args", "-p", "camera.x:=abc"], "Trying to set parameter 'camera.x' to 'abc' of type 'STRING'"),
        (["--params-file", "/nonexistent/params.yaml"], "parameters file /nonexistent/params.yaml not found"),
    ],
)
def test_bad_start_arguments_fail_with_one_line(args: list[str], message: str) -> None:
    import subprocess
    import sys

    from _node_probe import ros_env

    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "node", *args], capture_output=True, text=True, env=ros_env(), timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr
