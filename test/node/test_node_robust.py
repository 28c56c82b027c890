"""The node under bad input: every kind of malformed message gets a clear diagnostic, and a flood of
them does not stop it (a missing or corrupt map: test_node_nomap.py)."""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import Image, NavSatStatus

from _node_probe import (
    FAR_STEP_S,
    INPUTS,
    VALIDATION,
    Probe,
    Stamps,
    TownFrames,
    camera_info,
    fix_msg,
    heading_msg,
    image_msg,
    node_and_probe,
    status_of,
    to_time,
    values,
)
from mapval_ros.geo import yaw_to_quaternion

far_stamp = Stamps(FAR_STEP_S)


@pytest.fixture(scope="module")
def probe(town_frames, tmp_path_factory):
    with node_and_probe(
        town_frames.map_file,
        "qos.depth:=50",  # room for the bursts below
        log=tmp_path_factory.mktemp("node") / "node.log",
        name="probe_robust",
    ) as probe:
        yield probe


@pytest.fixture(scope="module", autouse=True)
def first_frame(probe: Probe, town_frames: TownFrames) -> DiagnosticStatus:
    """The node's answer to its very first frame, sent before any camera_info: autouse, so it is made before the
    module's first test, whichever that is (in random order too)."""
    stamp = far_stamp()
    probe.send_pose(stamp, town_frames.poses[0])
    probe.pub_seg.publish(image_msg(stamp, town_frames.labels[0]))
    return status_of(probe.diagnostic_at(stamp), VALIDATION)


def raw_image(stamp: float, height: int, width: int, encoding: str, step: int, data: bytes) -> Image:
    msg = Image()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = "camera"
    msg.height, msg.width, msg.encoding, msg.step, msg.is_bigendian = height, width, encoding, step, 0
    msg.data = array.array("B", data)  # one copy; assigning bytes converts element by element
    return msg


def bad_images(stamp: float, labels: np.ndarray) -> dict[str, Image]:
    h, w = labels.shape
    good = labels.tobytes()
    return {
        "image encoding 'rgb8' does not carry label_encoding 'labelIds'": raw_image(
            stamp, h, w, "rgb8", 3 * w, good * 3
        ),
        "image encoding 'rgba8' does not carry": raw_image(stamp, h, w, "rgba8", 4 * w, good * 4),
        "image encoding 'jpeg' does not carry": raw_image(stamp, h, w, "jpeg", w, good),
        f"step {w - 1} is smaller than width {w}": raw_image(stamp, h, w, "mono8", w - 1, good),
        f"data is {h * w - 100} bytes, expected step {w} x height {h}": raw_image(stamp, h, w, "mono8", w, good[:-100]),
        f"data is {h * w} bytes, expected step {w + 8} x height {h}": raw_image(stamp, h, w, "mono8", w + 8, good),
        "empty image: 0x0": raw_image(stamp, 0, 0, "mono8", 0, b""),
    }


def frame_until(probe: Probe, stamp: float, labels: np.ndarray, expected: str):
    """Send the frame until its status mentions ``expected``: the bad message on another topic just
    before it may not have been taken yet (topics are not ordered against each other)."""
    for attempt in range(100):
        t = stamp + 0.001 * attempt
        probe.pub_seg.publish(image_msg(t, labels))
        status = status_of(probe.diagnostic_at(t), VALIDATION)
        if expected in status.message:
            break
    return status


def test_a_frame_before_any_camera_info_says_so(first_frame: DiagnosticStatus) -> None:
    assert (first_frame.level, first_frame.message) == (
        DiagnosticStatus.WARN,
        "no camera_info received on /probe/camera_info",
    )


def test_each_malformed_kind_gets_a_clear_diagnostic(probe: Probe, town_frames: TownFrames) -> None:
    labels, pose = town_frames.labels[0], town_frames.poses[0]
    for expected, msg in bad_images(far_stamp(), labels).items():
        msg.header.stamp = to_time(stamp := far_stamp())
        probe.pub_info.publish(camera_info())
        probe.pub_seg.publish(msg)
        status = status_of(probe.diagnostic_at(stamp), VALIDATION)
        assert status.level == DiagnosticStatus.ERROR
        assert status.message.startswith("segmentation rejected: ") and expected in status.message, status.message

    bad_infos = {
        "camera_info K must be 9 finite numbers": camera_info(k=[math.nan] * 9),
        "focal lengths must be positive": camera_info(k=[0.0, 0.0, 1096.98, 0.0, 0.0, 513.1, 0.0, 0.0, 1.0]),
        "camera_info image size 0x0 is empty": camera_info(width=0, height=0),
        "mask 512x256 is not a resize of the 1000x1000 camera_info image": camera_info(width=1000, height=1000),
        "is not a pinhole matrix": camera_info(k=[2262.5, 0.0, 1096.98, 0.0, 2265.3, 513.1, 0.0, 0.0, 0.0]),
    }
    for expected, info in bad_infos.items():
        stamp = far_stamp()
        probe.pub_info.publish(info)
        probe.send_pose(stamp, pose)
        status = frame_until(probe, stamp, labels, expected)
        assert status.level == DiagnosticStatus.ERROR and status.message.startswith("camera_info unusable: ")
        assert expected in status.message, status.message

    bad_fixes = {
        "last fix rejected: status NO_FIX: no position": fix_msg(0, pose.lat, pose.lon, NavSatStatus.STATUS_NO_FIX),
        "last fix rejected: non-finite position: latitude nan": fix_msg(0, math.nan, pose.lon),
        "last fix rejected: non-finite position: latitude 49": fix_msg(0, pose.lat, math.inf),
        "last fix rejected: position out of range: latitude 91": fix_msg(0, 91.0, pose.lon),
    }
    for expected, fix in bad_fixes.items():
        stamp = far_stamp()
        fix.header.stamp = to_time(stamp)
        probe.pub_info.publish(camera_info())
        probe.pub_fix.publish(fix)
        probe.pub_heading.publish(heading_msg(stamp, yaw_to_quaternion(pose.yaw)))
        status = frame_until(probe, stamp, labels, expected)
        assert status.level == DiagnosticStatus.WARN and status.message.startswith("no pose for the frame: GPS fix: ")
        assert expected in status.message, status.message

    bad_headings = {
        "has no orientation": (0.0, 0.0, 0.0, 0.0),
        "orientation quaternion has norm 2, not 1": (0.0, 0.0, 0.0, 2.0),
        "last heading rejected: quaternion (nan, 0.0, 0.0, 1.0) has no orientation": (math.nan, 0.0, 0.0, 1.0),
    }
    for expected, q in bad_headings.items():
        stamp = far_stamp()
        probe.pub_fix.publish(fix_msg(stamp, pose.lat, pose.lon))
        probe.pub_heading.publish(heading_msg(stamp, q))
        status = frame_until(probe, stamp, labels, expected)
        assert status.level == DiagnosticStatus.WARN and "heading: " in status.message
        assert expected in status.message and "fix rejected" not in status.message, status.message
    no_orientation = heading_msg(stamp := far_stamp(), yaw_to_quaternion(pose.yaw))
    no_orientation.orientation_covariance[0] = -1.0
    probe.pub_fix.publish(fix_msg(stamp, pose.lat, pose.lon))
    probe.pub_heading.publish(no_orientation)
    expected = "orientation_covariance[0] is -1: the message carries no orientation"
    assert expected in frame_until(probe, stamp, labels, expected).message


def test_a_thousand_malformed_messages_then_good_frames_are_validated(probe: Probe, town_frames: TownFrames) -> None:
    """1200 malformed messages in batches of 4, each batch followed by good input: the good frames are
    validated and the node received (and rejected) every bad message."""
    labels, pose = town_frames.labels[0], town_frames.poses[0]
    rng = np.random.default_rng(5)
    images = list(bad_images(0.0, labels).values())
    _, array = probe.send_until_validated(far_stamp, labels, pose)
    before = values(status_of(array, INPUTS))
    sent = {"segmentation": 0, "fix": 0, "heading": 0, "camera_info": 0}
    validated = bad = 0
    for batch in range(300):
        for i in range(4):
            stamp = far_stamp()
            kind = int(rng.integers(0, 5))
            if kind == 0:
                image = images[int(rng.integers(0, len(images)))]
                image.header.stamp = to_time(stamp)
                probe.pub_seg.publish(image)
            elif kind == 1:
                probe.pub_fix.publish(
                    fix_msg(
                        stamp,
                        math.nan if i % 2 else pose.lat,
                        pose.lon,
                        NavSatStatus.STATUS_FIX if i % 2 else NavSatStatus.STATUS_NO_FIX,
                    )
                )
            elif kind == 2:
                probe.pub_heading.publish(heading_msg(stamp, (0.0, 0.0, 0.0, 0.0) if i % 2 else (0.0, 0.0, 3.0, 3.0)))
            elif kind == 3:
                probe.pub_info.publish(camera_info(width=0, height=0) if i % 2 else camera_info(k=[math.inf] * 9))
            else:
                probe.pub_seg.publish(raw_image(stamp, 4, 4, "mono8", 4, bytes(int(rng.integers(0, 16)))))
            sent[("segmentation", "fix", "heading", "camera_info", "segmentation")[kind]] += 1
            bad += 1
        good_stamp = far_stamp()
        probe.pub_info.publish(camera_info())
        probe.send_pose(good_stamp, pose)
        # Topics are not ordered against each other (and the node's callbacks share the GIL with its worker):
        # should the frame overtake its fix, heading or camera_info, send it again until they are in.
        for attempt in range(200):
            stamp = good_stamp + 0.001 * attempt
            probe.pub_seg.publish(image_msg(stamp, labels))
            sent["segmentation"] += 1
            array = probe.diagnostic_at(stamp)
            status = status_of(array, VALIDATION)
            if not status.message.startswith(("no pose", "camera_info unusable")):
                break
        assert "ios" in values(status), f"batch {batch}: {status.message}"
        assert float(values(status)["ios"]) > 0.9
        validated += 1
    assert bad == 1200 and validated == 300
    inputs = values(status_of(array, INPUTS))
    good = {"segmentation": 0, "fix": 300, "heading": 300, "camera_info": 300}  # good messages besides the frames
    for key, count in sent.items():
        received = int(inputs[f"{key}_received"]) - int(before[f"{key}_received"])
        assert received == count + good[key], (key, received, count)
    assert int(inputs["fix_rejected"]) - int(before["fix_rejected"]) == sent["fix"]
    assert int(inputs["heading_rejected"]) - int(before["heading_rejected"]) == sent["heading"]


def test_a_mask_with_values_of_no_label_is_validated_and_says_so(probe: Probe, town_frames: TownFrames) -> None:
    """Values no label has (another label set, an interpolating resize) are read as unlabeled, counted, and from
    1 % of the mask on make the frame WARN; the frame is still validated."""
    labels, pose = town_frames.labels[0], town_frames.poses[0]
    bad = labels.copy()
    rows = bad.shape[0] // 20
    bad[:rows] = 200  # about 5 % of the pixels, at the top of the image (sky, above the BEV's ground)
    stamp = far_stamp()
    probe.pub_info.publish(camera_info())
    probe.send_pose(stamp, pose)
    status = frame_until(probe, stamp, bad, "no labelIds label")
    assert status.level == DiagnosticStatus.WARN, status.message
    share = f"{100.0 * rows / bad.shape[0]:.1f} %"
    assert f"{share} of the mask's pixels are no labelIds label (read as unlabeled)" in status.message, status.message
    assert values(status)["label_pixels_unknown"] == str(rows * bad.shape[1]) and "ios" in values(status)
    stamp = far_stamp()
    probe.send_pose(stamp, pose)
    clean = frame_until(probe, stamp, labels, "IoS")
    assert clean.level == DiagnosticStatus.OK and values(clean)["label_pixels_unknown"] == "0", clean.message
