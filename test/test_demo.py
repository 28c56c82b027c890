"""mapval demo end to end: node and replayer as separate processes, monitor lines, overlays, summary, exit 0."""
from __future__ import annotations

import json
import subprocess
import sys

from _node_probe import ros_env


def test_demo_runs_the_sample_and_writes_overlays_and_summary(tmp_path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "mapval_ros", "demo", "--out", str(out), "--rate", "4"],
                          capture_output=True, text=True, env=ros_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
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
    assert "alarms raised: " in proc.stdout and "mean IoS " in proc.stdout


def test_demo_rejects_a_folder_that_is_not_a_bag(tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "mapval_ros", "demo", "--bag", str(tmp_path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, env=ros_env(), timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"mapval demo: error: {tmp_path} is not a rosbag2 bag (no metadata.yaml)"
