"""A missing or corrupt map at start: the node starts, reports ERROR "no map" and keeps running.

Its own module, so that no other node of the tests is running in the same graph meanwhile.
"""
from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from _node_probe import (INPUTS, REMAPS, VALIDATION, Probe, TownFrames, camera_info, image_msg, node_and_probe, ros_env,
                         start_node, status_of, stop_node)

_stamps = itertools.count(1)


def far_stamp() -> float:
    return 1_610_000_000.0 + 100.0 * next(_stamps)


@pytest.fixture(scope="module")
def town(tmp_path_factory) -> TownFrames:
    return TownFrames(tmp_path_factory.mktemp("town"), count=1)


@pytest.mark.parametrize("broken", ["missing", "corrupt"])
def test_node_starts_without_a_usable_map_and_reports_no_map(tmp_path, town: TownFrames, broken: str) -> None:
    if broken == "missing":
        # the `validator` entry point (`ros2 run mapval_ros validator`) with a converter-style parameters file
        map_file = tmp_path / "nowhere.osm.pbf"
        params = tmp_path / "mapval_params.yaml"
        params.write_text("mapval_validator:\n  ros__parameters:\n    camera: {x: 1.7, y: 0.1, z: 1.22, roll: 0.0, "
                          "pitch: 0.038, yaw: -0.0195}\n    label_encoding: labelIds\n")
        proc = subprocess.Popen([sys.executable, "-m", "mapval_ros.node.validator", "--ros-args",
                                 "--params-file", str(params), "-p", f"map_file:={map_file}", *REMAPS],
                                stdout=(tmp_path / "node.log").open("w"), stderr=subprocess.STDOUT, env=ros_env())
    else:
        map_file = tmp_path / "corrupt.osm.pbf"
        map_file.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes())
        proc = start_node(map_file, log=tmp_path / "node.log")
    probe = Probe(f"probe_nomap_{broken}")
    try:
        probe.wait_for_node(timeout=30)
        probe.wait(lambda: any(status_of(d, VALIDATION).level == DiagnosticStatus.STALE
                               and "no map: " in status_of(d, VALIDATION).message for d in probe.diagnostics),
                   10, "the STALE status with no map before any frame")
        stamp = far_stamp()
        probe.pub_info.publish(camera_info())
        probe.send_pose(stamp, town.poses[0])
        probe.pub_seg.publish(image_msg(stamp, town.labels[0]))
        array = probe.diagnostic_at(stamp)
        status = status_of(array, VALIDATION)
        assert status.level == DiagnosticStatus.ERROR and status.message.startswith("no map: "), status.message
        assert str(map_file) in status.message
        assert status_of(array, INPUTS).level == DiagnosticStatus.ERROR
        assert proc.poll() is None, "the node keeps running"
    finally:
        code = stop_node(proc)
        probe.close()
        assert code == 0, (tmp_path / "node.log").read_text()


def test_with_sim_time_and_no_clock_the_node_still_reports_stale(tmp_path, town: TownFrames) -> None:
    """The STALE republish is a watchdog on the steady clock: it must not wait for a /clock that never comes."""
    with node_and_probe(town.map_file, "use_sim_time:=true", log=tmp_path / "node.log", name="probe_sim_time") as probe:
        probe.wait(lambda: any(status_of(d, VALIDATION).level == DiagnosticStatus.STALE
                               and "no segmentation received" in status_of(d, VALIDATION).message
                               for d in probe.diagnostics),
                   10, "a STALE status without /clock")
