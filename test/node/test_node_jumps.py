"""The node validates every frame at its own pose when poses jump hundreds of metres every frame and topics race.

A Cityscapes-layout dataset of 2048×1024 ground-truth frames at places all over the
generated town_frames, converted to a bag as a user would; ``mapval validate`` gives each
frame's metrics. Then, with the node in its own process:

- this process sends the bag's frames at 30 Hz with new stamps, fix and heading
  sometimes after the image and sometimes missing: every frame is answered, each
  frame with its fix and heading is validated with ``mapval validate``'s metrics, a
  frame without gets WARN "no pose", and no alarm is raised on the ground truth;
- ``mapval replay --rate 4`` plays the bag: every frame is validated.

The node holds 100 m tiles (the town is smaller than one default 400 m tile), so
every jump needs another tile.

Nothing here depends on how fast the machine is (this test failed at load 5 when
it did): frames go out at up to 30 Hz but never more than ``AHEAD`` beyond the
last answered one, so a slow node slows the sender instead of dropping frames
from its queue; and the node's own waits (for a fix after its frame, for a tile,
an input silent) are the generous ``PATIENT`` ones, so a stalled process makes a
frame late, never "no pose" or "map tile not ready".
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix

from _node_probe import (
    ANSWER_TIMEOUT_S,
    VALIDATION,
    Probe,
    node_and_probe,
    ros_env,
    start_node,
    status_of,
    stop_node,
    to_time,
    values,
)
from _waiting import TIMEOUT_S
from mapval_ros.bag.convert import ConvertOptions, convert
from mapval_ros.geo import ground_distance_m
from mapval_ros.synth.generate import synthesize

SIZE = (2048, 1024)
FRAMES = 12
TILE_PARAMS = ("tile_radius_m:=100.0", "tile_prefetch_m:=20.0")
#: The node's waits at their longest: what they bound is a stall of the machine, not what is checked here.
PATIENT = ("pose_wait_s:=1.0", "tile_wait_s:=60.0", "stale_timeout_s:=600.0", "frame_queue:=10")
#: Frames sent beyond the last answered one: fewer than frame_queue, so none is ever dropped.
AHEAD = 4
BAG_TOPICS = {
    "camera_info": "/camera/camera_info",
    "fix": "/gps/fix",
    "heading": "/gps/heading",
    "segmentation": "/segmentation/ground_truth",
}
TYPES = {"camera_info": CameraInfo, "fix": NavSatFix, "heading": Imu, "segmentation": Image}


@dataclass
class BagFrame:
    name: str
    stamp_ns: int
    msgs: dict  # input name -> rclpy message


@dataclass
class ReplayData:
    map_file: Path
    bag: Path
    frames: list[BagFrame]  # in bag order
    expected: dict[str, dict[str, float]]  # frame name -> mapval validate's metrics


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> ReplayData:
    root = tmp_path_factory.mktemp("jumps")
    dataset = root / "cityscapes"
    # Rendered small, then enlarged (labels and camera images alike): the same 2048×1024 label PNGs go to
    # mapval validate and the bag.
    synthesize(dataset, frames=FRAMES, seed=11, size=(512, 256), errors="none")
    for pattern in ("gtFine/val/*/*_gtFine_labelIds.png", "leftImg8bit/val/*/*_leftImg8bit.png"):
        for path in sorted(dataset.glob(pattern)):
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(path), cv2.resize(image, SIZE, interpolation=cv2.INTER_NEAREST))
    convert(dataset, ConvertOptions(out=root / "bags", images="none"), progress=False)
    bag = root / "bags" / "darmstadt"
    csv_path = root / "metrics.csv"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapval_ros",
            "validate",
            "--dataset",
            str(dataset),
            "--split",
            "val",
            "--map",
            str(dataset / "town.osm"),
            "--out",
            str(csv_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == FRAMES
    by_time: dict[int, dict] = {}
    with Reader(bag) as reader:
        keys = {topic: key for key, topic in BAG_TOPICS.items()}
        for conn, ns, raw in reader.messages():
            if conn.topic in keys:
                key = keys[conn.topic]
                by_time.setdefault(ns, {})[key] = deserialize_message(bytes(raw), TYPES[key])
    frames = []
    for ns, msgs in sorted(by_time.items()):
        fix = msgs["fix"]
        row = min(rows, key=lambda r: ground_distance_m(float(r["lat"]), float(r["lon"]), fix.latitude, fix.longitude))
        frames.append(BagFrame(row["frame"], ns, msgs))
    assert len({f.name for f in frames}) == FRAMES
    expected = {r["frame"]: {k: float(r[k]) for k in ("ios", "iom", "dice")} for r in rows}
    return ReplayData(dataset / "town.osm", bag, frames, expected)


def jump_order(frames: list[BagFrame]) -> list[BagFrame]:
    """The frames in the order (of some thousand shuffles) whose shortest step, last to first too, is longest."""
    where = [(f.msgs["fix"].latitude, f.msgs["fix"].longitude) for f in frames]
    apart = np.array([[ground_distance_m(*a, *b) for b in where] for a in where])
    rng = np.random.default_rng(0)
    best = max((rng.permutation(len(frames)) for _ in range(3000)), key=lambda p: apart[p, np.roll(p, -1)].min())
    return [frames[i] for i in best]


def assert_metrics_equal(status: DiagnosticStatus, expected: dict[str, float], what: str) -> None:
    got = values(status)
    assert "ios" in got, f"{what}: {status.message}"
    for key, value in expected.items():
        assert float(got[key]) == pytest.approx(value, abs=0.01), f"{what}: {key}"


def publish(probe: Probe, frame: BagFrame, stamp: float, case: str) -> None:
    """One frame's messages restamped; ``case``: normal, late (fix and heading after the image), no_fix, no_heading."""
    t = to_time(stamp)
    for msg in frame.msgs.values():
        msg.header.stamp = t
    probe.pub_info.publish(frame.msgs["camera_info"])
    pose = [(probe.pub_fix, frame.msgs["fix"]), (probe.pub_heading, frame.msgs["heading"])]
    if case == "no_fix":
        pose = pose[1:]
    elif case == "no_heading":
        pose = pose[:1]
    if case != "late":
        for pub, msg in pose:
            pub.publish(msg)
    probe.pub_seg.publish(frame.msgs["segmentation"])
    if case == "late":
        for pub, msg in pose:
            pub.publish(msg)


def case_of(i: int) -> str:
    if i % 11 == 5:
        return "no_fix"
    if i % 13 == 7:
        return "no_heading"
    return "late" if i % 3 == 1 else "normal"


def test_frames_jumping_every_frame_at_30hz_with_racing_and_missing_fixes(data: ReplayData, tmp_path: Path) -> None:
    order = jump_order(data.frames)
    where = [(f.msgs["fix"].latitude, f.msgs["fix"].longitude) for f in order]
    jumps = [ground_distance_m(*a, *b) for a, b in zip(where, where[1:] + where[:1], strict=True)]
    assert min(jumps) > 100.0 and sorted(jumps)[len(jumps) // 2] > 200.0, jumps
    with node_and_probe(
        data.map_file,
        *TILE_PARAMS,
        *PATIENT,
        params_file=data.bag / "mapval_params.yaml",
        log=tmp_path / "node.log",
        name="probe_jumps",
        overlays=False,
    ) as probe:
        first = 1_600_000_000.0
        for attempt in range(20):  # the very first frame may overtake the first camera_info
            publish(probe, order[0], first + attempt, "normal")
            status = status_of(probe.diagnostic_at(first + attempt), VALIDATION)
            if not status.message.startswith("no camera_info"):
                break
        assert_metrics_equal(status, data.expected[order[0].name], "first frame")
        t0, n = first + 100.0, 8 * FRAMES
        stamps = [(t.sec, t.nanosec) for t in (to_time(t0 + i / 30.0) for i in range(n))]
        answers: dict[tuple[int, int], DiagnosticStatus] = {}

        def answered(count: int) -> Callable[[], bool]:
            """Whether frames 0 .. count - 1 have their answers (collected into ``answers``)."""

            def check() -> bool:
                for array in probe.diagnostics:
                    stamp = (array.header.stamp.sec, array.header.stamp.nanosec)
                    answers.setdefault(stamp, status_of(array, VALIDATION))
                return all(s in answers for s in stamps[:count])

            return check

        camera = threading.Event()  # never set: waiting on it is the camera's 1/30 s between frames
        for i in range(n):
            probe.wait(answered(max(0, i - AHEAD)), TIMEOUT_S, f"the answer to frame {i - AHEAD}")
            camera.wait(1.0 / 30.0)
            publish(probe, order[i % FRAMES], t0 + i / 30.0, case_of(i))
        try:
            probe.wait(answered(n), TIMEOUT_S, "an answer to every frame")
        except AssertionError:
            last = values(list(answers.values())[-1])
            pytest.fail(
                f"frames {[i for i, s in enumerate(stamps) if s not in answers]} of {n} not answered; "
                f"the node's counters: {last}"
            )
        cases = {"normal": 0, "late": 0, "no_fix": 0, "no_heading": 0}
        for i, stamp in enumerate(stamps):
            status, frame, case = answers[stamp], order[i % FRAMES], case_of(i)
            cases[case] += 1
            got = values(status)
            if case in ("no_fix", "no_heading"):
                assert status.level == DiagnosticStatus.WARN, (i, case, status.message)
                assert status.message.startswith("no pose for the frame: "), (i, case, status.message)
                assert "ios" not in got
            else:
                assert_metrics_equal(status, data.expected[frame.name], f"frame {i} ({case})")
                assert float(got["pose_age_s"]) == 0.0, (i, got["pose_age_s"])
                assert abs(float(got["latitude"]) - frame.msgs["fix"].latitude) < 1e-7
            assert status.level != DiagnosticStatus.ERROR, status.message
        assert min(cases.values()) >= 6, cases
        last = values(answers[stamps[-1]])
        assert last["frames_dropped"] == "0" and int(last["tile_loads"]) >= FRAMES, last
        assert all(values(s).get("alarms_raised", "0") == "0" for s in answers.values())
        assert not any("map tile" in s.message for s in answers.values())


def test_replay_of_the_bag_at_rate_4_validates_every_frame(data: ReplayData, tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    remaps = [arg for key, topic in BAG_TOPICS.items() for arg in ("-r", f"{key}:={topic}")]
    params = data.bag / "mapval_params.yaml"
    node = start_node(data.map_file, *TILE_PARAMS, *PATIENT, log=log, params_file=params, remaps=remaps)
    probe = Probe("probe_replay_jumps", overlays=False)
    try:
        probe.wait(lambda: probe.node.count_publishers("/diagnostics") > 0, ANSWER_TIMEOUT_S, "the node")
        replay = subprocess.run(
            [
                sys.executable,
                "-m",
                "mapval_ros",
                "replay",
                str(data.bag),
                "--rate",
                "4",
                "--topics",
                *BAG_TOPICS.values(),
                "--wait-for-subscribers",
                "1",
                "--wait-timeout",
                "30",
            ],
            capture_output=True,
            text=True,
            env=ros_env(),
            timeout=120,
        )
        assert replay.returncode == 0, replay.stderr
        for frame in data.frames:
            status = status_of(probe.diagnostic_at(frame.stamp_ns / 1e9), VALIDATION)
            assert_metrics_equal(status, data.expected[frame.name], frame.name)
            assert status.level == DiagnosticStatus.OK, status.message
        assert node.poll() is None, log.read_text()
    finally:
        code = stop_node(node)
        probe.close()
    assert code == 0, log.read_text()
    assert math.isfinite(float(values(status)["tile_wait_total_s"]))
