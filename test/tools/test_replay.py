"""mapval replay: a bag played by one process arrives whole, in order, with its stamps, in another."""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from _datasets import make_dataset
from _paths import PROJECT_ROOT
from mapval_ros.bag import messages as msgs
from mapval_ros.bag.convert import convert
from mapval_ros.bag.options import ConvertOptions
from mapval_ros.bag.plan import START_NS
from mapval_ros.tools.replay import ReplayError, ReplayOptions, parse_remaps

PROBE = PROJECT_ROOT / "test" / "replay_probe.py"
REPLAY = [sys.executable, "-m", "mapval_ros", "replay"]


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("replay")
    make_dataset(root / "cs", frames=3)
    convert(root / "cs", ConvertOptions(out=root / "bags", predictions=root / "cs" / "predictions"), progress=False)
    return root / "bags" / "testcity"


def bag_contents(path: Path) -> dict[str, list]:
    """topic → [[header stamp ns (0 without a header), sha1 of the CDR bytes]], as the probe reports them."""
    out: dict[str, list] = {}
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, data in reader.messages():
            if connection.topic == "/tf_static":
                continue
            msg = msgs.TYPESTORE.deserialize_cdr(data, connection.msgtype)
            stamp = msg.header.stamp if hasattr(msg, "header") else None  # a frame name has none
            out.setdefault(connection.topic, []).append(
                [stamp.sec * 1_000_000_000 + stamp.nanosec if stamp else 0, hashlib.sha1(data).hexdigest()]
            )
    return out, types


def expected_sizes(path: Path, topic: str) -> list[tuple[int, int]]:
    with Reader(path) as reader:
        return [(len(data), ns) for c, ns, data in reader.messages() if c.topic == topic]


def _probe(result_file: Path, specs: list[str], stdin: int) -> subprocess.Popen:
    """The probe (replay_probe.py) subscribed to ``specs``, writing what it received to ``result_file``; it
    leaves ROS when ``stdin`` closes (a pipe: when the test closes it; DEVNULL: once it has its messages)."""
    return subprocess.Popen(
        [sys.executable, str(PROBE), str(result_file), "60", *specs],
        stdin=stdin,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def run_probe_and_replay(
    tmp_path: Path, specs: list[str], replay_args: list[str]
) -> tuple[dict, subprocess.CompletedProcess]:
    result_file = tmp_path / "probe.json"
    probe = _probe(result_file, specs, subprocess.PIPE)
    try:
        assert probe.stdout.readline().strip() == "ready", probe.stderr.read()
        replay = subprocess.run(
            [
                *REPLAY,
                *replay_args,
                "--wait-for-subscribers",
                "1",
                "--wait-timeout",
                "30",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        _, probe_err = probe.communicate(timeout=90)  # closes its stdin: the replayer has gone, the probe may leave
    except subprocess.TimeoutExpired:
        probe.kill()
        pytest.fail(f"probe or replay did not finish; probe: {probe.communicate()[1]}")
    assert probe.returncode == 0, probe_err
    return json.loads(result_file.read_text()), replay


def test_every_message_arrives_in_order_with_its_stamps(bag: Path, tmp_path: Path) -> None:
    expected, types = bag_contents(bag)
    specs = [f"{topic}={types[topic]}:{len(items)}" for topic, items in expected.items()]
    received, replay = run_probe_and_replay(tmp_path, specs, [str(bag), "--rate", "10"])
    assert replay.returncode == 0, replay.stderr
    assert "tf2_msgs/msg/TFMessage is not installed" in replay.stderr  # skipped with a warning, not fatal
    assert {t: [m[:2] for m in items] for t, items in received.items()} == expected
    for topic, items in received.items():  # the bytes as sent, at most padded to 4-byte alignment
        sizes = [n for n, _ in expected_sizes(bag, topic)]
        assert [m[2] for m in items] == [n + (-n % 4) for n in sizes]
    assert len(received) == 8 and all(len(v) == 3 for v in received.values())  # 8 topics, 3 frames each
    assert f"published {8 * 3} messages" in replay.stdout


def test_topics_remap_clock_and_start_offset(bag: Path, tmp_path: Path) -> None:
    expected, types = bag_contents(bag)
    specs = [
        "/probe/fix=sensor_msgs/msg/NavSatFix:2",
        "/segmentation/ground_truth=sensor_msgs/msg/Image:2",
        "/clock=rosgraph_msgs/msg/Clock:2",
    ]
    received, replay = run_probe_and_replay(
        tmp_path,
        specs,
        [
            str(bag),
            "--topics",
            "/gps/fix",
            "/segmentation/ground_truth",
            "--remap",
            "/gps/fix:=/probe/fix",
            "--clock",
            "--start-offset",
            "1",
            "--rate",
            "4",
            "--qos",
            "reliable",
        ],
    )
    assert replay.returncode == 0, replay.stderr
    assert [m[:2] for m in received["/probe/fix"]] == expected["/gps/fix"][1:]
    assert [m[:2] for m in received["/segmentation/ground_truth"]] == expected["/segmentation/ground_truth"][1:]
    clock = [m[0] for m in received["/clock"]]
    assert clock == sorted(clock) and START_NS + 10**9 <= clock[0] and clock[-1] <= START_NS + 2 * 10**9
    assert "published 4 messages" in replay.stdout


def test_no_subscriber_within_the_timeout_is_an_error(bag: Path) -> None:
    replay = subprocess.run(
        [
            *REPLAY,
            str(bag),
            "--topics",
            "/gps/fix",
            "--remap",
            "/gps/fix:=/nobody/listens",
            "--wait-for-subscribers",
            "1",
            "--wait-timeout",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert replay.returncode == 2
    assert "no 1 subscriber(s) within 1 s on /nobody/listens" in replay.stderr


def test_bad_options_are_errors(bag: Path) -> None:
    with pytest.raises(ReplayError):
        parse_remaps(["/a=/b"])
    with pytest.raises(ReplayError):
        ReplayOptions(bag=bag, rate=0.0)
    replay = subprocess.run(
        [*REPLAY, str(bag), "--topics", "/nope"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert replay.returncode == 2 and "/nope not in" in replay.stderr


def test_ctrl_c_stops_a_looping_replay_cleanly(bag: Path, tmp_path: Path) -> None:
    result_file = tmp_path / "probe.json"
    # The probe leaves while the replayer goes on (stdin closed from the start); the replayer leaves later, alone.
    probe = _probe(result_file, ["/gps/fix=sensor_msgs/msg/NavSatFix:4"], subprocess.DEVNULL)
    replay = None
    try:
        assert probe.stdout.readline().strip() == "ready", probe.stderr.read()
        replay = subprocess.Popen(
            [
                *REPLAY,
                str(bag),
                "--topics",
                "/gps/fix",
                "--loop",
                "--rate",
                "10",
                "--wait-for-subscribers",
                "1",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        probe.communicate(timeout=60)  # 4 fixes of a 3-fix bag: the replay is in its second loop
        assert probe.returncode == 0 and replay.poll() is None
        replay.send_signal(signal.SIGINT)
        _, stderr = replay.communicate(timeout=30)
    finally:
        for process in (probe, replay):
            if process is not None and process.poll() is None:
                process.kill()
    assert replay.returncode == 130 and "interrupted" in stderr and "Traceback" not in stderr, stderr
    assert len(json.loads(result_file.read_text())["/gps/fix"]) == 4


def test_png_bags_play_their_compressed_images(tmp_path: Path) -> None:
    make_dataset(tmp_path / "cs", frames=2)
    convert(tmp_path / "cs", ConvertOptions(out=tmp_path / "bags", images="png"), progress=False)
    bag = tmp_path / "bags" / "testcity"
    expected, types = bag_contents(bag)
    assert types["/camera/image_raw/compressed"] == "sensor_msgs/msg/CompressedImage"
    received, replay = run_probe_and_replay(
        tmp_path,
        ["/camera/image_raw/compressed=sensor_msgs/msg/CompressedImage:2"],
        [str(bag), "--rate", "10", "--topics", "/camera/image_raw/compressed"],
    )
    assert replay.returncode == 0, replay.stderr
    assert [m[:2] for m in received["/camera/image_raw/compressed"]] == expected["/camera/image_raw/compressed"]


def _replay(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*REPLAY, *args, "--rate", "100"],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_a_damaged_chunk_is_skipped_with_one_warning(bag: Path, tmp_path: Path) -> None:
    damaged = Path(shutil.copytree(bag, tmp_path / "testcity"))
    path = damaged / "testcity.mcap"
    content = bytearray(path.read_bytes())
    content[content.index(b"camera_optical", 4096) + 200] ^= 0x40  # inside message data, far from the header
    path.write_bytes(bytes(content))
    result = _replay(str(damaged))
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 2 and "Traceback" not in result.stderr, result.stderr
    assert "skipping /tf_static (message type tf2_msgs/msg/TFMessage is not installed)" in lines[0]
    assert "skipped 1 damaged chunk(s)" in lines[1] and "CRC mismatch" in lines[1]


@pytest.mark.parametrize("damage", ["truncated", "eight bytes", "bad yaml", "sqlite"])
def test_an_unreadable_bag_is_one_line_and_exit_2(bag: Path, tmp_path: Path, damage: str) -> None:
    broken = Path(shutil.copytree(bag, tmp_path / "testcity"))
    mcap, metadata = broken / "testcity.mcap", broken / "metadata.yaml"
    if damage == "truncated":
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    elif damage == "eight bytes":
        mcap.write_bytes(mcap.read_bytes()[:8])
    elif damage == "bad yaml":
        metadata.write_text(metadata.read_text().replace("message_count: 3", "message_count: [3", 1))
    else:
        metadata.write_text(metadata.read_text().replace("storage_identifier: mcap", "storage_identifier: sqlite3"))
    result = _replay(str(broken))
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
    assert result.stderr.startswith("mapval replay: error: ")
