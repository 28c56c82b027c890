"""mapval convert: Cityscapes-layout frames → per-city MCAP bags, read back with rosbags and with mcap."""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from _datasets import CAMERA, SIZE, frame_files, make_dataset
from mapval_ros.bag import messages as msgs
from mapval_ros.bag.convert import Converter, convert
from mapval_ros.bag.direct_file import DirectFile
from mapval_ros.bag.options import BagError, ConvertOptions, TopicNames
from mapval_ros.bag.plan import START_NS
from mapval_ros.cli import worded
from mapval_ros.validation.camera import CameraModel


def read_bag(path: Path) -> dict[str, list]:
    """topic → [(bag time, message)] with rosbags' Reader and the Jazzy typestore."""
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for connection, ns, data in reader.messages():
            out.setdefault(connection.topic, []).append((ns, msgs.TYPESTORE.deserialize_cdr(data, connection.msgtype)))
    return out


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    make_dataset(tmp_path / "cs")
    return tmp_path / "cs"


def test_bag_reads_back_with_rosbags(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "bags"
    [summary] = convert(dataset, ConvertOptions(out=out, predictions=dataset / "predictions"), progress=False)
    assert summary.frames == 3 and not summary.skipped and not summary.warnings
    bag = read_bag(out / "testcity")
    topics = TopicNames()
    assert set(bag) == {
        topics.tf_static,
        topics.frame_name,
        topics.fix,
        topics.heading,
        topics.twist,
        topics.camera_info,
        topics.image,
        topics.ground_truth,
        topics.prediction,
    }

    names = sorted(p.name[: -len("_vehicle.json")] for p in (dataset / "vehicle/train/testcity").iterdir())
    for k, name in enumerate(names):
        expected_ns = START_NS + k * 1_000_000_000
        state = json.loads((dataset / "vehicle/train/testcity" / f"{name}_vehicle.json").read_text())
        ns, fix = bag[topics.fix][k]
        assert ns == expected_ns and fix.header.stamp.sec * 10**9 + fix.header.stamp.nanosec == ns
        assert bag[topics.frame_name][k] == (expected_ns, msgs.String(data=name))  # the name at the frame's time
        assert fix.latitude == state["gpsLatitude"] and fix.longitude == state["gpsLongitude"]
        assert fix.status.status == 0 and fix.status.service == 1 and math.isnan(fix.altitude)
        assert fix.position_covariance_type == 1 and fix.position_covariance[0] == 25.0

        labels = cv2.imread(
            str(dataset / "gtFine/train/testcity" / f"{name}_gtFine_labelIds.png"), cv2.IMREAD_UNCHANGED
        )
        ns, gt = bag[topics.ground_truth][k]
        assert ns == expected_ns and gt.encoding == "mono8" and (gt.width, gt.height) == SIZE
        assert gt.step == SIZE[0] and bytes(gt.data) == labels.tobytes()
        prediction = cv2.imread(
            str(dataset / "predictions/testcity" / f"{name}_pred_labelIds.png"), cv2.IMREAD_UNCHANGED
        )
        assert bytes(bag[topics.prediction][k][1].data) == prediction.tobytes()
        rgb = cv2.imread(str(dataset / "leftImg8bit/train/testcity" / f"{name}_leftImg8bit.png"))[:, :, ::-1]
        image = bag[topics.image][k][1]
        assert image.encoding == "rgb8" and image.step == 3 * SIZE[0] and bytes(image.data) == rgb.tobytes()

        ns, info = bag[topics.camera_info][k]
        scaled = CameraModel.from_json(CAMERA).scaled(*SIZE)
        assert info.header.frame_id == msgs.FRAME_OPTICAL and (info.width, info.height) == SIZE
        np.testing.assert_array_equal(info.k, [scaled.fx, 0, scaled.u0, 0, scaled.fy, scaled.v0, 0, 0, 1])
        np.testing.assert_array_equal(info.p, [scaled.fx, 0, scaled.u0, 0, 0, scaled.fy, scaled.v0, 0, 0, 0, 1, 0])
        assert info.distortion_model == "plumb_bob" and not info.d.any()

        twist = bag[topics.twist][k][1].twist
        assert twist.linear.x == state["speed"] and twist.angular.z == state["yawRate"]

    # Heading, by hand: north-bound (compass 0°) is ENU yaw +90°, east-bound (90°) is yaw 0.
    s = math.sqrt(0.5)
    north, east, south_west = (bag[topics.heading][k][1] for k in range(3))
    assert (north.orientation.z, north.orientation.w) == pytest.approx((s, s))
    assert (east.orientation.z, east.orientation.w) == pytest.approx((0.0, 1.0))
    # compass 225° (south-west) is ENU yaw −135°
    assert (south_west.orientation.z, south_west.orientation.w) == pytest.approx(
        (math.sin(math.radians(-67.5)), math.cos(math.radians(-67.5)))
    )
    assert north.header.frame_id == "base_link" and north.linear_acceleration_covariance[0] == -1.0
    assert north.orientation_covariance[8] == pytest.approx(msgs.HEADING_SIGMA_RAD**2)

    stamps = [ns for ns, _ in bag[topics.fix]]
    assert stamps == sorted(stamps) and len(set(stamps)) == 3
    [(ns, tf)] = bag[topics.tf_static]
    assert ns == START_NS
    mount, optical = tf.transforms
    assert (mount.header.frame_id, mount.child_frame_id) == ("base_link", "camera")
    t = mount.transform.translation
    assert (t.x, t.y, t.z) == (1.7, 0.1, 1.22)
    q = mount.transform.rotation
    rotated = _rotate((q.x, q.y, q.z, q.w), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(rotated, CameraModel.from_json(CAMERA).rotation[:, 0], atol=1e-12)
    assert (optical.child_frame_id, optical.transform.rotation.w) == ("camera_optical", 0.5)


def _rotate(q: tuple[float, float, float, float], v: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    u = np.array([x, y, z])
    return 2 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2 * w * np.cross(u, v)


def test_metadata_params_and_mcap_reader(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "bags"
    convert(dataset, ConvertOptions(out=out, compress="zstd"), progress=False)
    bag_dir = out / "testcity"
    assert sorted(p.name for p in bag_dir.iterdir()) == ["mapval_params.yaml", "metadata.yaml", "testcity.mcap"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["testcity.mcap"] and info["message_count"] == 1 + 3 * 7
    assert info["starting_time"]["nanoseconds_since_epoch"] == START_NS
    assert info["duration"]["nanoseconds"] == 2_000_000_000
    by_topic = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert by_topic["/tf_static"]["topic_metadata"]["type"] == "tf2_msgs/msg/TFMessage"
    assert by_topic["/tf_static"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert by_topic["/camera/image_raw"]["message_count"] == 3
    assert by_topic["/gps/heading"]["topic_metadata"]["type"] == "sensor_msgs/msg/Imu"
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for t in by_topic.values())

    params = yaml.safe_load((bag_dir / "mapval_params.yaml").read_text())
    camera = params["mapval_validator"]["ros__parameters"]["camera"]
    assert camera == {"x": 1.7, "y": 0.1, "z": 1.22, "roll": 0.0, "pitch": 0.038, "yaw": -0.0195}
    assert all(isinstance(v, float) for v in camera.values())
    assert params["mapval_validator"]["ros__parameters"]["label_encoding"] == "labelIds"

    rosbags_view = read_bag(bag_dir)
    with (bag_dir / "testcity.mcap").open("rb") as handle:
        decoded = list(make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 1 + 3 * 7
    fixes = [(m.log_time, ros.latitude, ros.longitude) for _, ch, m, ros in decoded if ch.topic == "/gps/fix"]
    assert fixes == [(ns, f.latitude, f.longitude) for ns, f in rosbags_view["/gps/fix"]]
    labels = [bytes(ros.data) for _, ch, _, ros in decoded if ch.topic == "/segmentation/ground_truth"]
    assert labels == [bytes(m.data) for _, m in rosbags_view["/segmentation/ground_truth"]]
    tf = next(ros for _, ch, _, ros in decoded if ch.topic == "/tf_static")
    assert tf.transforms[0].child_frame_id == "camera"


def test_image_sized_frames_read_back_byte_exact(tmp_path: Path) -> None:
    """Frames whose images exceed a chunk go the streaming path: the same bytes for rosbags, mcap and the PNGs."""
    root = tmp_path / "cs"
    size = (2048, 1024)  # RGB 6 MiB, labels 2 MiB: each its own chunk
    names = make_dataset(root, frames=2, size=size)
    out = tmp_path / "bags"
    convert(root, ConvertOptions(out=out, predictions=root / "predictions"), progress=False)
    bag_dir = out / "testcity"
    bag = read_bag(bag_dir)
    with (bag_dir / "testcity.mcap").open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        decoded = {
            (ch.topic, m.log_time): bytes(ros.data)
            for _, ch, m, ros in reader.iter_decoded_messages()
            if ch.topic.startswith(("/camera/image", "/segmentation"))
        }
    assert summary.statistics.message_count == 1 + 2 * 8
    assert summary.statistics.message_start_time == START_NS
    assert summary.statistics.message_end_time == START_NS + 1_000_000_000
    for k, name in enumerate(names):
        files = frame_files(root, "train", "testcity", name)
        rgb = cv2.imread(str(files["leftImg8bit"]))[:, :, ::-1]
        labels = cv2.imread(str(files["gtFine"]), cv2.IMREAD_UNCHANGED)
        prediction = cv2.imread(str(root / "predictions/testcity" / f"{name}_pred_labelIds.png"), cv2.IMREAD_UNCHANGED)
        for topic, pixels in (
            ("/camera/image_raw", rgb),
            ("/segmentation/ground_truth", labels),
            ("/segmentation/prediction", prediction),
        ):
            ns, message = bag[topic][k]
            assert (message.width, message.height) == size
            assert bytes(message.data) == pixels.tobytes() == decoded[(topic, ns)]


def test_refuses_to_overwrite_without_force(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "bags"
    convert(dataset, ConvertOptions(out=out, images="none"), progress=False)
    before = (out / "testcity" / "testcity.mcap").stat().st_mtime_ns
    with pytest.raises(BagError, match="exist\\(s\\); use force to overwrite$"):
        convert(dataset, ConvertOptions(out=out), progress=False)
    assert (out / "testcity" / "testcity.mcap").stat().st_mtime_ns == before
    [summary] = convert(dataset, ConvertOptions(out=out, force=True), progress=False)
    assert "/camera/image_raw" in summary.messages and "/camera/image_raw" in read_bag(out / "testcity")
    assert sorted(p.name for p in out.iterdir()) == ["testcity"]  # no temporary folder left


def test_error_during_writing_leaves_no_bag(dataset: Path, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "bags"
    calls = []

    def interrupted(self, *args):
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(Converter, "_write_frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        convert(dataset, ConvertOptions(out=out), progress=False)
    assert calls and list(out.iterdir()) == []


def test_missing_and_corrupt_files_skip_or_fail(dataset: Path, tmp_path: Path) -> None:
    names = sorted(p.name[: -len("_camera.json")] for p in (dataset / "camera/train/testcity").iterdir())
    (dataset / "leftImg8bit/train/testcity" / f"{names[0]}_leftImg8bit.png").unlink()
    corrupt = dataset / "gtFine/train/testcity" / f"{names[2]}_gtFine_labelIds.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n not really a PNG")
    [summary] = convert(dataset, ConvertOptions(out=tmp_path / "a"), progress=False)
    assert summary.frames == 1
    reasons = dict(summary.skipped)
    assert "missing leftImg8bit image" in reasons[names[0]]
    assert str(corrupt) in reasons[names[2]]
    # The remaining frame keeps its slot: the missing image took none, so it is the first.
    assert [ns for ns, _ in read_bag(tmp_path / "a" / "testcity")["/gps/fix"]] == [START_NS]
    with pytest.raises(BagError, match="missing leftImg8bit image"):
        convert(dataset, ConvertOptions(out=tmp_path / "b", strict=True), progress=False)
    assert not (tmp_path / "b" / "testcity").exists()
    [summary] = convert(dataset, ConvertOptions(out=tmp_path / "c", images="none"), progress=False)
    with pytest.raises(BagError, match=str(corrupt)):
        convert(dataset, ConvertOptions(out=tmp_path / "d", images="none", strict=True), progress=False)
    assert list((tmp_path / "d").iterdir()) == []


def test_one_bag_per_city_and_calibration_disagreement_warns(tmp_path: Path) -> None:
    root = tmp_path / "cs"
    make_dataset(root, city="aaa", frames=2)
    odd = json.loads(json.dumps(CAMERA))
    odd["extrinsic"]["pitch"] = 0.05
    make_dataset(root, city="bbb", frames=3)
    odd_name = "bbb_000001_000019"
    (root / "camera/train/bbb" / f"{odd_name}_camera.json").write_text(json.dumps(odd))
    warnings: list[str] = []
    summaries = convert(
        root, ConvertOptions(out=tmp_path / "bags", images="none"), warn=warnings.append, progress=False
    )
    assert [(s.city, s.frames) for s in summaries] == [("aaa", 2), ("bbb", 3)]
    assert len(warnings) == 1 and "bbb" in warnings[0] and odd_name in warnings[0]
    params = yaml.safe_load((tmp_path / "bags/bbb/mapval_params.yaml").read_text())
    assert params["mapval_validator"]["ros__parameters"]["camera"]["pitch"] == 0.038  # the majority
    [summary] = convert(root, ConvertOptions(out=tmp_path / "only", cities=["aaa"], images="none"), progress=False)
    assert summary.city == "aaa" and sorted(p.name for p in (tmp_path / "only").iterdir()) == ["aaa"]


def test_corrected_poses_and_topic_names(dataset: Path, tmp_path: Path) -> None:
    names = sorted(p.name[: -len("_camera.json")] for p in (dataset / "camera/train/testcity").iterdir())
    poses = tmp_path / "poses.csv"
    poses.write_text(f"frame,lat,lon,heading_deg,dice\n{names[0]},49.5,8.5,0.0,0.9\n{names[2]},49.6,8.6,90.0,0.8\n")
    warnings: list[str] = []
    topics = TopicNames().with_overrides({"fix_corrected": "/loc/fix", "image": "/cam/rgb"})
    convert(
        dataset, ConvertOptions(out=tmp_path / "bags", poses=poses, topics=topics), warn=warnings.append, progress=False
    )
    bag = read_bag(tmp_path / "bags" / "testcity")
    corrected = [(ns, m.latitude, m.longitude) for ns, m in bag["/loc/fix"]]
    assert corrected == [(START_NS, 49.5, 8.5), (START_NS + 2 * 10**9, 49.6, 8.6)]
    assert "/cam/rgb" in bag and "/camera/image_raw" not in bag
    assert any("1 of 3 frames have no corrected pose" in w for w in warnings)
    with pytest.raises(BagError, match="unknown topic key"):
        TopicNames().with_overrides({"imgae": "/x"})


def test_cli_on_a_synthesized_dataset(tmp_path: Path) -> None:
    """mapval synth (its own town) → mapval convert, the way bags/ is made; exit 2 on an existing bag."""
    env = dict(os.environ)
    root, out = tmp_path / "syn", tmp_path / "bags"

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "mapval_ros", *args], capture_output=True, text=True, env=env, timeout=120
        )

    result = run("synth", "--out", str(root), "--frames", "2", "--size", "256x128")
    assert result.returncode == 0, result.stderr
    result = run(
        "convert",
        "--cityscapes",
        str(root),
        "--out",
        str(out),
        "--predictions",
        str(root / "predictions"),
        "--compress",
        "zstd",
        "--rate",
        "2",
    )
    assert result.returncode == 0, result.stderr
    assert "2 frames" in result.stdout and "/segmentation/prediction: 2 messages" in result.stdout
    [bag_dir] = list(out.iterdir())
    bag = read_bag(bag_dir)
    assert [ns for ns, _ in bag["/gps/fix"]] == [START_NS, START_NS + 500_000_000]
    assert bag["/camera/camera_info"][0][1].width == 256
    result = run("convert", "--cityscapes", str(root), "--out", str(out))
    assert result.returncode == 2 and "--force" in result.stderr and result.stderr.count("\n") == 1
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    result = run("convert", "--cityscapes", str(root), "--out", str(blocked / "bags"))
    assert result.returncode == 1 and str(blocked) in result.stderr and result.stderr.count("\n") == 1  # no traceback


def test_a_frame_larger_than_its_slot_comes_back_as_bytes(dataset: Path, tmp_path: Path, monkeypatch) -> None:
    """The same messages whether a frame fits its shared slot or not (its bytes then travel by pipe)."""
    from mapval_ros.bag import slots
    from mapval_ros.bag.plan import plan_city
    from mapval_ros.dataset import CityscapesDataset, find_predictions

    options = ConvertOptions(out=tmp_path, predictions=dataset / "predictions")
    plan = plan_city(
        CityscapesDataset(dataset),
        "testcity",
        options,
        find_predictions(dataset / "predictions"),
        None,
        skip=lambda name, reason: pytest.fail(f"{name} skipped: {reason}"),
    )
    job = plan.jobs[0]
    capacity = slots.frame_bytes(job)
    shared = bytearray(capacity + 16)
    monkeypatch.setattr(slots, "_SHARED", memoryview(shared))
    placed = slots.encode_frame_to_slot(job, 16, capacity, {})
    in_slot = [(key, bytes(shared[start : start + length])) for key, start, length, _ in placed]
    assert all(crc is None for *_, crc in placed)  # small messages: the writer computes their chunk's CRC
    as_bytes = slots.encode_frame_to_slot(job, 0, 100, {})
    assert [key for key, _ in in_slot] == [
        "frame_name",
        "fix",
        "heading",
        "twist",
        "camera_info",
        "image",
        "ground_truth",
        "prediction",
    ]
    assert [(key, bytes(data)) for key, data in as_bytes] == in_slot
    # Placed for uncopied writing: each image where it was asked to start, modulo a block; the same bytes.
    phases = {"image": 4095, "ground_truth": 0, "prediction": 1234}
    aligned = slots.encode_frame_to_slot(job, 16, capacity, phases)
    starts = {key: start for key, start, _, _ in aligned}
    assert {key: starts[key] % DirectFile.BLOCK_BYTES for key in phases} == phases
    assert [(key, bytes(shared[start : start + length])) for key, start, length, _ in aligned] == in_slot


def test_large_images_go_from_the_slots_to_the_file_uncopied(tmp_path: Path, monkeypatch) -> None:
    """After the first frames, the workers place images where the writer can take them uncopied; same bytes."""
    from mapval_ros.bag import direct_file

    uncopied = []
    close = direct_file.DirectFile.close

    def counting_close(self) -> None:
        uncopied.append(self.uncopied_bytes)
        close(self)

    monkeypatch.setattr(direct_file.DirectFile, "close", counting_close)
    frames = 12
    names = make_dataset(tmp_path / "cs", frames=frames, size=(1024, 512))
    [summary] = convert(
        tmp_path / "cs",
        ConvertOptions(out=tmp_path / "bags", predictions=tmp_path / "cs" / "predictions", workers=2),
        progress=False,
    )
    assert summary.frames == frames
    bag = read_bag(tmp_path / "bags" / "testcity")
    for name, (_, gt), (_, image) in zip(
        names, bag["/segmentation/ground_truth"], bag["/camera/image_raw"], strict=True
    ):
        files = frame_files(tmp_path / "cs", "train", "testcity", name)
        assert bytes(gt.data) == cv2.imread(str(files["gtFine"]), cv2.IMREAD_UNCHANGED).tobytes()
        assert bytes(image.data) == cv2.imread(str(files["leftImg8bit"]), cv2.IMREAD_COLOR_RGB).tobytes()
    # 2 workers, 5 slots: frame 6 is the first placed from a frame of the steady size (frame 1; frame 0 also
    # carries /tf_static), so frames 6–11 go uncopied but for a block at each end of each image (an earlier
    # frame's image may happen to be aligned by chance). At 1024×512 only the RGB image (1.5 MiB) is large.
    per_frame = 3 * 1024 * 512
    [total] = uncopied
    assert 0.99 * 6 * per_frame <= total <= frames * per_frame
    # And the file is the one the copying path writes, byte for byte.
    monkeypatch.setattr(direct_file.DirectFile, "write_large", direct_file.DirectFile.write)
    convert(
        tmp_path / "cs",
        ConvertOptions(out=tmp_path / "copied", predictions=tmp_path / "cs" / "predictions", workers=2),
        progress=False,
    )
    assert uncopied[1] == 0
    assert (tmp_path / "copied" / "testcity" / "testcity.mcap").read_bytes() == (
        tmp_path / "bags" / "testcity" / "testcity.mcap"
    ).read_bytes()


def test_png_images_are_the_datasets_own_bytes_as_compressed_images(dataset: Path, tmp_path: Path) -> None:
    """--images png: CompressedImage on <image topic>/compressed, the PNG unchanged, format as image_transport's."""
    names = sorted(p.name[: -len("_camera.json")] for p in (dataset / "camera/train/testcity").iterdir())
    [summary] = convert(dataset, ConvertOptions(out=tmp_path / "bags", images="png"), progress=False)
    assert summary.frames == 3 and summary.messages["/camera/image_raw/compressed"] == 3
    bag = read_bag(tmp_path / "bags" / "testcity")
    assert "/camera/image_raw" not in bag
    for k, name in enumerate(names):
        ns, image = bag["/camera/image_raw/compressed"][k]
        path = dataset / "leftImg8bit/train/testcity" / f"{name}_leftImg8bit.png"
        assert image.format == "rgb8; png compressed bgr8" and image.header.frame_id == msgs.FRAME_OPTICAL
        assert image.header.stamp.sec * 10**9 + image.header.stamp.nanosec == ns == START_NS + k * 10**9
        assert bytes(image.data) == path.read_bytes()
        # What compressed_image_transport's decoder does with that format: decode (BGR), convert to rgb8.
        decoded = cv2.cvtColor(cv2.imdecode(image.data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        np.testing.assert_array_equal(decoded, cv2.imread(str(path), cv2.IMREAD_COLOR_RGB))
    with Reader(tmp_path / "bags" / "testcity") as reader:
        [connection] = [c for c in reader.connections if c.topic == "/camera/image_raw/compressed"]
        assert connection.msgtype == "sensor_msgs/msg/CompressedImage"


def test_png_mode_checks_the_files_it_does_not_decode(tmp_path: Path) -> None:
    root = tmp_path / "cs"
    names = make_dataset(root, frames=5)
    images = [root / "leftImg8bit/train/testcity" / f"{name}_leftImg8bit.png" for name in names]
    flipped = bytearray(images[0].read_bytes())
    flipped[len(flipped) // 2] ^= 0x01
    images[0].write_bytes(bytes(flipped))
    images[1].write_bytes(images[1].read_bytes()[:-20])
    cv2.imwrite(str(images[2]), np.zeros((SIZE[1], SIZE[0]), np.uint8))  # grey, not RGB
    cv2.imwrite(str(images[3]), np.zeros((SIZE[1] // 2, SIZE[0] // 2, 3), np.uint8))  # another size
    [summary] = convert(root, ConvertOptions(out=tmp_path / "bags", images="png"), progress=False)
    reasons = dict(summary.skipped)
    assert summary.frames == 1 and len(reasons) == 4
    assert "CRC mismatch" in reasons[names[0]] and str(images[0]) in reasons[names[0]]
    assert "truncated PNG" in reasons[names[1]]
    assert "8-bit RGB" in reasons[names[2]] and reasons[names[2]].endswith("(use images raw)")
    assert worded(reasons[names[2]], argparse.Namespace(images="png")).endswith("(use --images raw)")  # the CLI's
    assert f"its camera image {images[3]} is {SIZE[0] // 2}×{SIZE[1] // 2}" in reasons[names[3]]


def test_a_city_of_unconvertible_frames_says_their_reasons_with_the_flags(tmp_path: Path) -> None:
    """The error of a city none of whose frames converts keeps the reasons' parameters: the CLI says --images."""
    root = tmp_path / "cs"
    names = make_dataset(root, frames=2)
    for name in names:  # grey, not the RGB that png mode stores
        image = root / "leftImg8bit/train/testcity" / f"{name}_leftImg8bit.png"
        cv2.imwrite(str(image), np.zeros(SIZE[::-1], np.uint8))
    with pytest.raises(BagError, match="no frame could be converted, no bag written") as raised:
        convert(root, ConvertOptions(out=tmp_path / "bags", images="png"), progress=False)
    assert str(raised.value).count("(use images raw)") == 2
    result = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "convert", "--cityscapes", str(root), "--out", str(tmp_path / "cli")]
        + ["--images", "png"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and result.stderr.count("(use --images raw)") == 2, result.stderr


def test_frames_with_implausible_fields_are_skipped_with_their_reasons(tmp_path: Path) -> None:
    """The dataset reader's plausibility check (check_frame) in the converter: no fx 1e308 or fix at 0,0 in a bag."""
    root = tmp_path / "cs"
    names = make_dataset(root, frames=5)
    files = [frame_files(root, "train", "testcity", name) for name in names]
    camera = json.loads(json.dumps(CAMERA))
    camera["intrinsic"]["fx"] = 1e308
    files[0]["camera"].write_text(json.dumps(camera))
    for k, changes in ((1, {"gpsLatitude": 0.0, "gpsLongitude": 0.0}), (2, {"gpsHeading": 1e308})):
        state = json.loads(files[k]["vehicle"].read_text())
        files[k]["vehicle"].write_text(json.dumps({**state, **changes}))
    cv2.imwrite(str(files[3]["gtFine"]), np.zeros((2 * SIZE[1], 2 * SIZE[0] + 4), np.uint8))  # not a downscale
    [summary] = convert(root, ConvertOptions(out=tmp_path / "bags"), progress=False)
    reasons = dict(summary.skipped)
    assert summary.frames == 1 and sorted(reasons) == names[:4]
    assert "fx 1e+308" in reasons[names[0]] and "GPS position is 0, 0" in reasons[names[1]]
    assert "not a compass heading" in reasons[names[2]] and "not the calibrated 2048×1024" in reasons[names[3]]
    bag = read_bag(tmp_path / "bags" / "testcity")
    [(_, fix)] = bag["/gps/fix"]
    assert (fix.latitude, fix.longitude) != (0.0, 0.0) and bag["/camera/camera_info"][0][1].k[0] < 1e6
    with pytest.raises(BagError, match="fx 1e\\+308.*\\(strict\\)$"):
        convert(root, ConvertOptions(out=tmp_path / "strict", strict=True), progress=False)
