"""mapval demo end to end: node and replayer as separate processes, monitor lines, overlays, summary, exit 0."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _node_probe import ros_env

PROJECT_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One ``mapval demo`` on the sample in bags/ (about 10 s), shared by the tests that read its output."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    proc = subprocess.run([sys.executable, "-m", "mapval_ros", "demo", "--out", str(out), "--rate", "4"],
                          capture_output=True, text=True, env=ros_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc


def test_demo_runs_the_sample_and_writes_overlays_and_summary(demo_run) -> None:
    out, proc = demo_run
    lines = proc.stdout.splitlines()
    assert any(line.startswith("[OK   ] mapval_validator: road validation: IoS ") for line in lines), proc.stdout
    assert "\033[" not in proc.stdout, "plain lines when stdout is not a terminal"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames_in_bag"] >= 1
    assert summary["frames_processed"] + summary["frames_dropped"] == summary["frames_in_bag"]
    assert summary["frames_validated"] >= 0.75 * summary["frames_in_bag"]
    assert 0.5 < summary["mean_dice"] <= 1.0
    assert len(summary["frames"]) == summary["frames_processed"]
    bev = sorted((out / "overlays").glob("*_bev.png"))
    camera = sorted((out / "overlays").glob("*_camera.png"))
    assert len(bev) == summary["frames_validated"] and len(camera) == summary["frames_validated"]
    assert f"frames: {summary['frames_in_bag']} in the bag" in proc.stdout
    assert "alarms raised: " in proc.stdout and "alarms cleared: " in proc.stdout and "mean IoS " in proc.stdout


def test_demo_on_the_sample_raises_and_clears_the_fp_and_fn_alarms(demo_run) -> None:
    """The sample's schedule (bags/README.md): a false-positive stretch, clean frames, a false-negative
    stretch, clean frames; with the node's default alarm parameters both alarms are raised, then cleared."""
    out, proc = demo_run
    summary = json.loads((out / "summary.json").read_text())
    raised = " ".join(summary["alarm_messages"])
    assert re.search(r"false-positive road: IoS 0\.\d+ < 0\.85", raised), summary["alarm_messages"]
    assert re.search(r"false-negative road: IoM 0\.\d+ < 0\.85", raised), summary["alarm_messages"]
    assert summary["alarms_raised"] >= 2
    cleared = [c.split(" at ")[0] for c in summary["cleared_alarms"]]
    assert {"false-positive road", "false-negative road"} <= set(cleared), summary["cleared_alarms"]
    assert summary["alarms_cleared"] == len(summary["cleared_alarms"])
    # The FP alarm is raised during the FP stretch and cleared before the FN one is raised.
    levels = [f["level"] for f in summary["frames"]]
    assert levels[-1] == "OK" and "WARN" in levels
    first_fn = next(i for i, f in enumerate(summary["frames"]) if f["message"].startswith("false-negative road"))
    assert any(f["message"].startswith("false-positive road") for f in summary["frames"][:first_fn])
    assert summary["frames"][first_fn - 1]["level"] == "OK"
    assert f"alarms raised: {summary['alarms_raised']} (" in proc.stdout
    assert f"alarms cleared: {summary['alarms_cleared']} (" in proc.stdout


def test_demo_rejects_a_folder_that_is_not_a_bag(tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "mapval_ros", "demo", "--bag", str(tmp_path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, env=ros_env(), timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"mapval demo: error: {tmp_path} is not a rosbag2 bag (no metadata.yaml)"


def test_without_bags_the_demo_makes_the_same_sample(tmp_path) -> None:
    """An install without bags/ generates the sample: the same messages and map, so the same alarms."""
    from rosbags.rosbag2 import Reader

    from mapval_ros.tools.demo import generate_sample

    def messages(bag):
        with Reader(bag) as reader:
            return [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages()]

    sample = generate_sample(tmp_path)
    shipped = PROJECT_ROOT / "bags"
    assert messages(sample.bag) == messages(shipped / "darmstadt")
    assert sample.map_file.read_bytes() == (shipped / "town.osm").read_bytes()
