"""The camera overlay on a CompressedImage: image_transport's <image>/compressed topic, PNG bytes as published."""

from __future__ import annotations

import array
import math

import cv2
import numpy as np
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CompressedImage

from _node_probe import ANSWER_TIMEOUT_S, VALIDATION, Stamps, TownFrames, node_and_probe, status_of, to_time, values
from mapval_ros.geo import GeoPose, quaternion_to_yaw, yaw_to_quaternion
from mapval_ros.image_messages.compressed_image import PNG_RGB8_FORMAT
from mapval_ros.node.usage import INPUTS
from mapval_ros.validation.validator import FrameValidator

next_stamp = Stamps()


def compressed_msg(stamp: float, data: bytes, fmt: str = PNG_RGB8_FORMAT) -> CompressedImage:
    msg = CompressedImage()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = "camera"
    msg.format = fmt
    msg.data = array.array("B", data)
    return msg


def test_camera_overlay_is_drawn_on_the_compressed_camera_image(tmp_path, town_frames: TownFrames) -> None:
    camera_rgb = np.random.default_rng(5).integers(0, 256, (512, 1024, 3), dtype=np.uint8)
    ok, png = cv2.imencode(".png", camera_rgb[:, :, ::-1])
    assert ok
    with node_and_probe(
        town_frames.map_file,
        "camera_image:=true",
        "image_transport:=compressed",
        "overlay_max_hz:=0.0",
        log=tmp_path / "node.log",
        name="probe_compressed",
    ) as probe:
        publisher = probe.node.create_publisher(CompressedImage, "/probe/image/compressed", QoSProfile(depth=10))
        probe.wait(
            lambda: publisher.get_subscription_count() > 0,
            ANSWER_TIMEOUT_S,
            "the node to subscribe to image/compressed",
        )
        # --help's input names, remapped by the probe's -r NAME:=/probe/NAME; the image under image_transport's name
        expected = {*(f"/probe/{name}" for name in INPUTS), "/probe/image/compressed"}
        probe.wait(
            lambda: (
                "mapval_validator" in probe.node.get_node_names()
                and {topic for topic, _ in probe.node.get_subscriber_names_and_types_by_node("mapval_validator", "/")}
                == expected
            ),
            20,
            "the node's subscriptions in the graph",
        )
        assert (
            "/probe/image/compressed",
            ["sensor_msgs/msg/CompressedImage"],
        ) in probe.node.get_subscriber_names_and_types_by_node("mapval_validator", "/")

        def stamps() -> float:  # each try sends its camera image first
            stamp = next_stamp()
            publisher.publish(compressed_msg(stamp, png.tobytes()))
            return stamp

        for _ in range(20):
            stamp, array_ = probe.send_until_validated(stamps, town_frames.labels[0], town_frames.poses[0])
            if "camera_image" not in values(status_of(array_, VALIDATION)):  # its camera image had arrived in time
                break
        assert "camera_image" not in values(status_of(array_, VALIDATION))
        t = to_time(stamp)
        probe.wait(
            lambda: any(m.header.stamp == t for m in probe.overlays["camera"]), ANSWER_TIMEOUT_S, "the camera overlay"
        )
        cam = next(m for m in probe.overlays["camera"] if m.header.stamp == t)

        for _ in range(20):  # a broken image: the overlay falls back to the label colours and says why
            bad = next_stamp()
            publisher.publish(compressed_msg(bad, b"\x89PNG broken"))
            said = values(status_of(probe.send_frame(bad, town_frames.labels[0], town_frames.poses[0]), VALIDATION))
            if said.get("camera_image", "").startswith("rejected"):
                break
        assert said["camera_image"] == "rejected: CompressedImage data (11 bytes) is not a readable png file"
    lat, lon = (float(v) for v in values(status_of(array_, VALIDATION))["tile_center"].split(","))
    yaw = quaternion_to_yaw(*yaw_to_quaternion(town_frames.poses[0].yaw))
    pose = GeoPose(town_frames.poses[0].lat, town_frames.poses[0].lon, math.atan2(math.sin(yaw), math.cos(yaw)))
    rgb = cv2.resize(camera_rgb, (512, 256), interpolation=cv2.INTER_AREA)
    expected = (
        FrameValidator(town_frames.camera, (512, 256))
        .validate(town_frames.labels[0], town_frames.source.tile(lat, lon, 400.0), pose, camera_overlay=True, rgb=rgb)
        .camera_overlay
    )
    np.testing.assert_array_equal(np.frombuffer(cam.data, np.uint8).reshape(expected.shape), expected)
