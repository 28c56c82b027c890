"""The validator node on the real Lanelet2 map: a node process, a probe in this one, frames ray-cast over the lanes.

Its own module, so that no other node of the tests is running in the same graph meanwhile.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from _node_probe import REMAPS, VALIDATION, Probe, Stamps, TownFrames, node_and_probe, ros_env, status_of, values
from mapval_ros.geo import GeoPose
from mapval_ros.validation.validator import FrameValidator

next_stamp = Stamps()


@pytest.fixture(scope="module")
def lanes(lanelet2_map: Path, tmp_path_factory) -> TownFrames:
    return TownFrames(tmp_path_factory.mktemp("lanes"), count=3, size=(1024, 512), seed=7, map_file=lanelet2_map)


@pytest.fixture(scope="module")
def probe(lanes: TownFrames, tmp_path_factory):
    with node_and_probe(
        lanes.map_file, "map_format:=lanelet2", log=tmp_path_factory.mktemp("node") / "node.log", name="probe_lanelet2"
    ) as probe:
        yield probe


def test_ground_truth_frames_score_near_1_and_as_the_frame_validator_does(probe: Probe, lanes: TownFrames) -> None:
    validator = FrameValidator(lanes.camera, (1024, 512))
    for labels, pose in zip(lanes.labels, lanes.poses, strict=True):
        _, array = probe.send_until_validated(next_stamp, labels, pose)
        got = values(status_of(array, VALIDATION))
        assert float(got["dice"]) >= 0.97 and float(got["ios"]) >= 0.97 and float(got["iom"]) >= 0.97, got
        lat, lon = (float(v) for v in got["tile_center"].split(","))
        tile = lanes.source.tile(lat, lon, 400.0)
        assert len(tile) > 0 and set(tile.highway) <= {"road", "highway"}
        expected = validator.validate(labels, tile, pose).metrics
        for key in ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2"):
            assert float(got[key]) == pytest.approx(getattr(expected, key), rel=1e-5, abs=1e-9), key


def test_a_pose_one_lane_off_scores_lower(probe: Probe, lanes: TownFrames) -> None:
    """Shifted 3.5 m to the left of the lane the frame was cast in: the map now disagrees with the frame."""
    labels, pose = lanes.labels[0], lanes.poses[0]
    local = lanes.source.tile(pose.lat, pose.lon, 50.0).frame
    lat, lon = local.to_geodetic(-3.5 * math.sin(pose.yaw), 3.5 * math.cos(pose.yaw))
    _, array = probe.send_until_validated(next_stamp, labels, GeoPose(float(lat), float(lon), pose.yaw))
    assert float(values(status_of(array, VALIDATION))["dice"]) < 0.95


def test_a_lanelet2_map_read_as_osm_stops_the_start_with_one_line(lanelet2_map: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapval_ros",
            "node",
            "--map",
            str(lanelet2_map),
            "--map-format",
            "osm",
            "--ros-args",
            *REMAPS,
        ],
        capture_output=True,
        text=True,
        env=ros_env(),
        timeout=60,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"mapval_validator: error: {lanelet2_map}: no roads of the configured classes in this file "
        "(no highway objects at all)"
    ]
