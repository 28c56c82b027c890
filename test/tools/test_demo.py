"""mapval demo end to end: node and replayer as separate processes, monitor lines, overlays, summary, exit 0."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from _node_probe import ros_env
from _paths import PROJECT_ROOT
from mapval_ros.tools.demo import node_command, replayed_topics
from mapval_ros.tools.demo_plan import DemoPlan, Sample


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One ``mapval demo`` on the sample in bags/ (about 10 s), shared by the tests that read its output."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "demo", "--out", str(out), "--rate", "4"],
        capture_output=True,
        text=True,
        env=ros_env(),
        timeout=300,
    )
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
    stretch, clean frames; with the node's default alarm parameters the FP alarm is raised at frame 4 and
    cleared at frame 10, the FN and dice alarms raised at frame 13 and cleared at 19; each said on its own."""
    out, proc = demo_run
    summary = json.loads((out / "summary.json").read_text())
    raised = [(r["alarm"], r["metric"], r["frame"]) for r in summary["raised"]]
    assert raised == [
        ("false-positive road", "IoS", 4),
        ("false-negative road", "IoM", 13),
        ("road disagreement", "dice", 13),
    ], summary["raised"]
    assert re.fullmatch(r"IoS 0\.\d+ < 0\.85", summary["raised"][0]["message"])
    assert summary["alarms_raised"] == len(summary["raised"])
    cleared = [(c["alarm"], c["frame"]) for c in summary["cleared"]]
    assert cleared == [("false-positive road", 10), ("false-negative road", 19), ("road disagreement", 19)]
    assert summary["alarms_cleared"] == len(summary["cleared"])
    levels = [f["level"] for f in summary["frames"]]
    assert levels[-1] == "OK" and "WARN" in levels
    assert [f["frame"] for f in summary["frames"]] == sorted(f["frame"] for f in summary["frames"])
    lines = proc.stdout.splitlines()
    at = lines.index(f"  alarms raised: {summary['alarms_raised']}")
    assert lines[at + 1] == (
        f"    false-positive road at frame 4 ({summary['raised'][0]['stamp']}): {summary['raised'][0]['message']}"
    )
    assert f"    road disagreement at frame 19 ({summary['cleared'][2]['stamp']})" in lines
    frame4 = next(f for f in summary["frames"] if f["frame"] == 4)
    assert (out / "overlays" / f"frame0004_{frame4['stamp']}_bev.png").is_file()


def test_online_equals_offline_every_frame_of_the_replayed_bag_as_validate_bag_says(demo_run, tmp_path) -> None:
    """The node, fed by the replayer (separate processes), and ``mapval validate --bag`` on the same bag with the
    same parameters: every frame the node validated has validate --bag's numbers, status and alarms at its stamp."""
    out, _ = demo_run
    summary = json.loads((out / "summary.json").read_text())
    bags, offline = PROJECT_ROOT / "bags", tmp_path / "offline.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "validate", "--bag", str(bags / "darmstadt"),
         "--map", str(bags / "town.osm"), "--out", str(offline)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    rows = {row["stamp"]: row for row in csv.DictReader(offline.open())}
    assert len(rows) == summary["frames_in_bag"]
    online = [frame for frame in summary["frames"] if "ios" in frame]
    assert len(online) >= summary["frames_in_bag"] - 1  # the first frame may meet its tile still being cut
    for frame in online:
        row = rows[frame["stamp"]]
        assert row["index"] == str(frame["frame"]) and (row["level"], row["message"]) == (
            frame["level"],
            frame["message"],
        )
        assert frame["name"] == row["frame"] == f"darmstadt_{int(row['index']):06d}_000019"  # both name the frame
        for key in ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2", "visible_area_m2"):  # diagnostics: 6 digits
            assert float(row[key]) == pytest.approx(frame[key], rel=5e-6, abs=5e-4), (frame["frame"], key)
    raised = [(r["alarm"], r["frame"]) for r in summary["raised"]]
    cleared = [(c["alarm"], c["frame"]) for c in summary["cleared"]]
    by_index = sorted(rows.values(), key=lambda row: int(row["index"]))
    assert raised == [
        (a.rsplit(" ", 1)[0], int(r["index"])) for r in by_index for a in r["alarms_raised"].split("; ") if a
    ]
    assert cleared == [
        (a.rsplit(" ", 1)[0], int(r["index"])) for r in by_index for a in r["alarms_cleared"].split("; ") if a
    ]


def test_demo_rejects_a_folder_that_is_not_a_bag(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "demo", "--bag", str(tmp_path), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=ros_env(),
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"mapval demo: error: {tmp_path} is not a rosbag2 bag (no metadata.yaml)"


@pytest.mark.parametrize("case", ["missing map", "corrupt map", "out is a file", "negative rate"])
def test_bad_demo_input_is_one_line_before_anything_starts_or_is_written(tmp_path, case: str) -> None:
    """Checked before the node starts: no 30 s of "no map" per frame, no folder left behind, no raw errno."""
    bag = PROJECT_ROOT / "bags" / "darmstadt"
    out = tmp_path / "out"
    args = ["--bag", str(bag), "--out", str(out)]
    if case == "missing map":
        args += ["--map", str(tmp_path / "missing.osm")]
        expected = f"{tmp_path / 'missing.osm'}: no such file"
    elif case == "corrupt map":
        (tmp_path / "bad.osm.pbf").write_bytes(b"junk" * 100)
        args += ["--map", str(tmp_path / "bad.osm.pbf")]
        expected = f"{tmp_path / 'bad.osm.pbf'}: not a readable OSM file"
    elif case == "out is a file":
        out.write_text("mine")
        expected = f"--out {out} exists and is not a folder"
    else:
        args += ["--rate", "-2"]
        expected = "--rate must be a positive factor, got -2"
    before = sorted(tmp_path.rglob("*"))
    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "demo", *args], capture_output=True, text=True, env=ros_env(), timeout=60
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mapval demo: error: {expected}"), proc.stderr
    assert proc.stdout == "" and sorted(tmp_path.rglob("*")) == before
    if case == "out is a file":
        assert out.read_text() == "mine"


def test_the_node_takes_the_camera_image_raw_or_compressed_as_the_bag_holds_it() -> None:
    sample = Sample(Path("bag"), Path("town.osm"), None)
    base = {"/segmentation/prediction": 20, "/camera/camera_info": 20, "/gps/fix": 20, "/gps/heading": 20}
    for topic, transport in (("/camera/image_raw", "raw"), ("/camera/image_raw/compressed", "compressed")):
        plan = DemoPlan(sample, "/segmentation/prediction", {**base, topic: 20}, (), 1.0)
        command = node_command(plan)
        assert "image:=/camera/image_raw" in command and f"image_transport:={transport}" in command
        assert topic in replayed_topics(plan)
    plan = DemoPlan(sample, "/segmentation/prediction", base, (), 1.0)
    assert "camera_image:=true" not in node_command(plan) and len(replayed_topics(plan)) == 4


def test_without_bags_the_demo_makes_the_same_sample(tmp_path) -> None:
    """An install without bags/ generates the sample: the same messages and map, so the same alarms."""
    from rosbags.rosbag2 import Reader

    from mapval_ros.tools.demo_plan import generate_sample

    def messages(bag):
        with Reader(bag) as reader:
            return [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages()]

    sample = generate_sample(tmp_path)
    shipped = PROJECT_ROOT / "bags"
    assert messages(sample.bag) == messages(shipped / "darmstadt")
    assert sample.map_file.read_bytes() == (shipped / "town.osm").read_bytes()
