"""mapval demo end to end: node and replayer as separate processes, monitor lines, overlays, summary, exit 0."""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from _node_probe import ros_env
from _paths import PROJECT_ROOT
from mapval_ros.runtime.alarms import Debounce, default_alarms
from mapval_ros.tools.demo import node_command, replayed_topics, ros_environment
from mapval_ros.tools.demo_plan import DemoPlan, Sample

#: The sample's stretches of false-positive and false-negative road (bags/README.md).
FP_FRAMES, FN_FRAMES = set(range(2, 6)), set(range(11, 15))


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One ``mapval demo`` on the sample in bags/ (about 10 s), shared by the tests that read its output; run as
    the README's first command runs it, with no ``ROS_AUTOMATIC_DISCOVERY_RANGE`` in the environment."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    env = {k: v for k, v in ros_env().items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    proc = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "demo", "--out", str(out), "--rate", "4"],
        capture_output=True,
        text=True,
        env=env,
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


def _warn_alarms(frames: list[dict]) -> tuple[list[tuple[str, str, int]], list[tuple[str, int]]]:
    """The alarms the node's default rule raises and clears on ``frames`` (the validated ones, in order), at the
    WARN thresholds: raised when 3 of the last 5 frames are below, cleared after 5 in a row that are not; a frame
    the node dropped is no frame to it. (alarm, metric, frame) raised and (alarm, frame) cleared, in frame order."""
    rule = Debounce()
    raised, cleared = [], []
    for alarm in default_alarms():
        window: list[bool] = []
        up, good = False, 0
        for frame in (f for f in frames if not math.isnan(f[alarm.metric])):
            bad = frame[alarm.metric] < alarm.warn
            window = (window + [bad])[-rule.window_n :]
            if up:
                good = 0 if bad else good + 1
                if good == rule.clear_m:
                    up, window, good = False, [], 0
                    cleared.append((alarm.meaning, frame["frame"]))
            elif sum(window) >= rule.raise_k:
                up, good = True, 0
                raised.append((alarm.meaning, alarm.label, frame["frame"]))
    return sorted(raised, key=lambda r: r[2]), sorted(cleared, key=lambda c: c[1])


def test_demo_on_the_sample_raises_and_clears_the_fp_and_fn_alarms(demo_run) -> None:
    """The sample's schedule (bags/README.md): a false-positive stretch, clean frames, a false-negative
    stretch, clean frames; with the node's default alarm parameters the FP alarm is raised at frame 4 and
    cleared at frame 10, the FN and dice alarms raised at frame 13 and cleared at 19; each said on its own.
    Those frame numbers hold when the node answers every frame; on a busy machine it may drop one, so the
    alarms are judged by the frames it answered, and the numbers above are asserted when it answered all."""
    out, proc = demo_run
    summary = json.loads((out / "summary.json").read_text())
    answered = [f for f in summary["frames"] if "ios" in f]
    seen = {f["frame"] for f in answered}
    assert {f["frame"] for f in answered if f["ios"] < 0.85} == FP_FRAMES & seen
    assert {f["frame"] for f in answered if f["iom"] < 0.85} == FN_FRAMES & seen
    raised = [(r["alarm"], r["metric"], r["frame"]) for r in summary["raised"]]
    cleared = [(c["alarm"], c["frame"]) for c in summary["cleared"]]
    assert (raised, cleared) == _warn_alarms(answered), summary["raised"]
    assert [r[0] for r in raised] == ["false-positive road", "false-negative road", "road disagreement"]
    if seen >= set(range(1, summary["frames_in_bag"])):  # frame 0 may meet its tile still being cut
        assert raised == [
            ("false-positive road", "IoS", 4),
            ("false-negative road", "IoM", 13),
            ("road disagreement", "dice", 13),
        ]
        assert cleared == [("false-positive road", 10), ("false-negative road", 19), ("road disagreement", 19)]
    assert re.fullmatch(r"IoS 0\.\d+ < 0\.85", summary["raised"][0]["message"])
    assert summary["alarms_raised"] == len(summary["raised"])
    assert summary["alarms_cleared"] == len(summary["cleared"])
    levels = [f["level"] for f in summary["frames"]]
    assert "WARN" in levels and levels[-1] == ("OK" if len(cleared) == len(raised) else "WARN")
    assert [f["frame"] for f in summary["frames"]] == sorted(f["frame"] for f in summary["frames"])
    lines = proc.stdout.splitlines()
    at = lines.index(f"  alarms raised: {summary['alarms_raised']}")
    first = summary["raised"][0]
    assert lines[at + 1] == f"    false-positive road at frame {first['frame']} ({first['stamp']}): {first['message']}"
    for event in summary["cleared"]:
        assert f"    {event['alarm']} at frame {event['frame']} ({event['stamp']})" in lines
    frame = next(f for f in summary["frames"] if f["frame"] == first["frame"])
    assert (out / "overlays" / f"frame{frame['frame']:04d}_{frame['stamp']}_bev.png").is_file()


def test_the_demo_talks_to_itself_only_whatever_the_shell_says(monkeypatch) -> None:
    for shell in (None, "SUBNET"):
        if shell is None:
            monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
        else:
            monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", shell)
        assert ros_environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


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
    by_index = sorted(rows.values(), key=lambda row: int(row["index"]))
    offline_raised = [
        (a.rsplit(" ", 1)[0], int(r["index"])) for r in by_index for a in r["alarms_raised"].split("; ") if a
    ]
    offline_cleared = [
        (a.rsplit(" ", 1)[0], int(r["index"])) for r in by_index for a in r["alarms_cleared"].split("; ") if a
    ]
    # validate --bag follows the node's rule on every frame; the node followed it on the frames it answered
    # (the test above): with every frame answered (frame 0 may not be) the two say the same alarms.
    frames = [{"frame": int(r["index"]), **{m: float(r[m]) for m in ("ios", "iom", "dice")}} for r in by_index]
    expected_raised, expected_cleared = _warn_alarms(frames)
    assert offline_raised == [(alarm, frame) for alarm, _, frame in expected_raised]
    assert offline_cleared == expected_cleared
    if {f["frame"] for f in online} >= set(range(1, len(rows))):
        assert [(r["alarm"], r["frame"]) for r in summary["raised"]] == offline_raised
        assert [(c["alarm"], c["frame"]) for c in summary["cleared"]] == offline_cleared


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
