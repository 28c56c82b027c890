"""The node with what the study learnt on one drive (thresholds.yaml, roi.png), replaying a second drive's bag.

The second drive crosses the world of the ``erroneous`` dataset (its seed as the world seed) at the true
poses (no GPS noise), in stretches: clean frames, then false-positive road, clean, false-negative road. It is
converted to a bag as a user would (``mapval convert``) and played by ``mapval replay`` into ``mapval node``
started with the bag's parameters and the study's ``thresholds.yaml``: separate processes, as on a vehicle.
The node is given the learn study's ``repaired.osm`` when the study repairs the map (the default once map
repair is in), else the map as mapped.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import NavSatFix

from _node_probe import VALIDATION, Probe, ros_env, start_node, stop_node, values
from _study import EXTRACT, MAP_ERROR
from mapval_ros.bag.convert import ConvertOptions, convert
from mapval_ros.geo import ground_distance_m
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.truth import read_truth

#: Clean, false-positive road, clean (long enough for the first alarm to clear: clear_m 5), false-negative road.
#: The third false-positive frame stands on a road the map lacks, so it is not judged: six make three judged ones.
STRETCHES = (("none", 6), ("fp:12x4", 6), ("none", 7), ("fn:12x4", 5))
SIZE = (2048, 1024)
BAG_TOPICS = {
    "camera_info": "/camera/camera_info",
    "fix": "/gps/fix",
    "heading": "/gps/heading",
    "segmentation": "/segmentation/prediction",
}


@pytest.fixture(scope="module")
def drive_bag(tmp_path_factory, osm_dir: Path) -> tuple[Path, Path, list[str]]:
    """(bag, map, the frame names in bag order)."""
    root = tmp_path_factory.mktemp("node_drive")
    dataset = root / "cityscapes"
    schedule = ",".join(f"{kind}*{count}" for kind, count in STRETCHES)
    frames = sum(count for _, count in STRETCHES)
    synthesize(
        dataset,
        osm_dir / EXTRACT,
        frames=frames,
        seed=16,
        world_seed=5,
        size=(256, 128),
        errors=schedule,
        map_error=MAP_ERROR,
    )
    # The bag carries the Cityscapes calibration at its 2048×1024: the frames are enlarged to it, as labels are.
    for pattern in ("gtFine/val/*/*_labelIds.png", "leftImg8bit/val/*/*.png", "predictions/*/*.png"):
        for path in sorted(dataset.glob(pattern)):
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(path), cv2.resize(image, SIZE, interpolation=cv2.INTER_NEAREST))
    convert(
        dataset, ConvertOptions(out=root / "bags", images="none", predictions=dataset / "predictions"), progress=False
    )
    bag = root / "bags" / "darmstadt"
    truth = read_truth(dataset)
    names = []
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic == BAG_TOPICS["fix"]:
                fix = deserialize_message(bytes(raw), NavSatFix)
                at = (fix.latitude, fix.longitude)
                names.append(
                    min(truth, key=lambda n: ground_distance_m(truth[n]["true_lat"], truth[n]["true_lon"], *at))
                )
    assert names == sorted(truth)  # one fix a frame, in frame order
    return bag, Path(next(iter(truth.values()))["map"]), names


def test_the_node_alarms_with_the_type_on_errors_and_not_on_clean_stretches(
    drive_bag: tuple[Path, Path, list[str]], erroneous_report: Path, tmp_path: Path
) -> None:
    bag, given_map, names = drive_bag
    repaired = erroneous_report / "repaired.osm"
    map_file = repaired if repaired.is_file() else given_map
    log = tmp_path / "node.log"
    remaps = [arg for key, topic in BAG_TOPICS.items() for arg in ("-r", f"{key}:={topic}")]
    remaps += ["--params-file", str(erroneous_report / "thresholds.yaml")]  # after the bag's: its alarms win
    node = start_node(map_file, log=log, params_file=bag / "mapval_params.yaml", remaps=remaps)
    probe = Probe("probe_study_drive", overlays=False)
    try:
        probe.wait(lambda: probe.node.count_publishers("/diagnostics") > 0, 30, "the node")
        replay = subprocess.run(
            [sys.executable, "-m", "mapval_ros", "replay", str(bag), "--rate", "4", "--topics", *BAG_TOPICS.values()]
            + ["--wait-for-subscribers", "1", "--wait-timeout", "30"],
            capture_output=True,
            text=True,
            env=ros_env(),
            timeout=180,
        )
        assert replay.returncode == 0, replay.stderr
        probe.wait(lambda: len(validated(probe)) >= len(names), 60, "every frame's diagnostics")
        statuses = validated(probe)
        assert node.poll() is None, log.read_text()
    finally:
        code = stop_node(node)
        probe.close()
    assert code == 0, log.read_text()
    ends = [sum(count for _, count in STRETCHES[: i + 1]) - 1 for i in range(len(STRETCHES))]
    for i in range(ends[0] + 1):  # the first clean stretch: nothing raised
        assert values(statuses[i]).get("alarms_raised", "0") == "0", (names[i], statuses[i].message)
    assert "false-positive road" in statuses[ends[1]].message, statuses[ends[1]].message
    assert "false-negative road" not in statuses[ends[1]].message
    assert statuses[ends[2]].level == DiagnosticStatus.OK, statuses[ends[2]].message  # cleared over clean road
    assert "false-negative road" in statuses[ends[3]].message, statuses[ends[3]].message
    assert "false-positive road" not in statuses[ends[3]].message


def _true(frame: dict) -> tuple[float, float]:
    return frame["true_lat"], frame["true_lon"]


def validated(probe: Probe) -> list:
    """The validation status of every frame the node answered (validated, or not judged), in stamp order."""
    by_stamp = {}
    for array in probe.diagnostics:
        status = next((s for s in array.status if s.name == VALIDATION), None)
        if status is not None and ("ios" in values(status) or status.message.startswith("not judged")):
            by_stamp[(array.header.stamp.sec, array.header.stamp.nanosec)] = status
    return [by_stamp[k] for k in sorted(by_stamp)]
