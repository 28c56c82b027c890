"""The map at start and later: a missing or unreadable map file stops the start (one line, exit 2); no map given
and a map that fails later (a tile that cannot be read) are diagnostics, and the node keeps running.

Its own module, so that no other node of the tests is running in the same graph meanwhile.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from _node_probe import (
    ANSWER_TIMEOUT_S,
    FAR_STEP_S,
    INPUTS,
    REMAPS,
    VALIDATION,
    Stamps,
    TownFrames,
    camera_info,
    image_msg,
    node_and_probe,
    ros_env,
    status_of,
)
from mapval_ros.map import open_map, write_index

far_stamp = Stamps(FAR_STEP_S)


def _broken_map(tmp_path: Path, broken: str) -> Path:
    if broken == "missing":
        return tmp_path / "nowhere.osm.pbf"
    if broken == "directory":
        path = tmp_path / "maps.osm"
        path.mkdir()
        return path
    path = tmp_path / "corrupt.osm.pbf"
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    return path


@pytest.mark.parametrize("entry", ["mapval node", "validator"])
@pytest.mark.parametrize("broken", ["missing", "directory", "corrupt"])
def test_a_missing_or_unreadable_map_stops_the_start_with_one_line(tmp_path, broken: str, entry: str) -> None:
    map_file = _broken_map(tmp_path, broken)
    if entry == "mapval node":
        args = [sys.executable, "-m", "mapval_ros", "node", "--map", str(map_file), "--ros-args", *REMAPS]
    else:  # the executable ros2 run starts, with a converter-style parameters file
        params = tmp_path / "mapval_params.yaml"
        params.write_text(
            "mapval_validator:\n  ros__parameters:\n    camera: {x: 1.7, y: 0.1, z: 1.22, roll: 0.0, "
            "pitch: 0.038, yaw: -0.0195}\n    label_encoding: labelIds\n"
        )
        args = [
            sys.executable,
            "-m",
            "mapval_ros.node.main",
            "--ros-args",
            "--params-file",
            str(params),
            "-p",
            f"map_file:={map_file}",
            *REMAPS,
        ]
    before = sorted(tmp_path.iterdir())
    proc = subprocess.run(args, capture_output=True, text=True, env=ros_env(), timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mapval_validator: error: {map_file}"), proc.stderr
    assert proc.stdout == ""
    assert sorted(tmp_path.iterdir()) == before


def test_without_a_map_the_node_starts_and_reports_no_map(tmp_path, town_frames: TownFrames) -> None:
    with node_and_probe(None, log=tmp_path / "node.log", name="probe_nomap_empty") as probe:
        probe.wait(
            lambda: any(
                status_of(d, VALIDATION).level == DiagnosticStatus.STALE
                and "no map: " in status_of(d, VALIDATION).message
                for d in probe.diagnostics
            ),
            ANSWER_TIMEOUT_S,
            "the STALE status with no map before any frame",
        )
        stamp = far_stamp()
        probe.pub_info.publish(camera_info())
        probe.send_pose(stamp, town_frames.poses[0])
        probe.pub_seg.publish(image_msg(stamp, town_frames.labels[0]))
        array = probe.diagnostic_at(stamp)
        status = status_of(array, VALIDATION)
        assert status.level == DiagnosticStatus.ERROR, status.message
        assert status.message == "no map: parameter map_file is empty"
        assert status_of(array, INPUTS).level == DiagnosticStatus.ERROR


def test_a_tile_that_cannot_be_read_later_is_a_diagnostic(tmp_path, town_frames: TownFrames) -> None:
    """The index opens at start; overwritten while the node runs, its next tile query fails: a WARN, no exit."""
    index = tmp_path / "town.roads.sqlite"
    write_index(open_map(town_frames.map_file), index)
    with node_and_probe(index, log=tmp_path / "node.log", name="probe_nomap_later") as probe:
        index.write_bytes(bytes(index.stat().st_size))
        for _ in range(20):  # until the failed load is reported (a first frame may overtake its camera_info)
            stamp = far_stamp()
            probe.pub_info.publish(camera_info())
            probe.send_pose(stamp, town_frames.poses[0])
            probe.pub_seg.publish(image_msg(stamp, town_frames.labels[0]))
            status = status_of(probe.diagnostic_at(stamp), VALIDATION)
            if not status.message.startswith(("no camera_info", "no pose")):
                break
        assert status.level == DiagnosticStatus.WARN, status.message
        assert status.message.startswith("no map coverage at ") and "road index query failed" in status.message


def test_with_sim_time_and_no_clock_the_node_still_reports_stale(tmp_path, town_frames: TownFrames) -> None:
    """The STALE republish is a watchdog on the steady clock: it must not wait for a /clock that never comes."""
    with node_and_probe(
        town_frames.map_file, "use_sim_time:=true", log=tmp_path / "node.log", name="probe_sim_time"
    ) as probe:
        probe.wait(
            lambda: any(
                status_of(d, VALIDATION).level == DiagnosticStatus.STALE
                and "no segmentation received" in status_of(d, VALIDATION).message
                for d in probe.diagnostics
            ),
            ANSWER_TIMEOUT_S,
            "a STALE status without /clock",
        )
