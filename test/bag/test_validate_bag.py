"""``mapval validate --bag``: a converted bag gives ``validate --dataset``'s numbers, in every container, whole or
cut short, one bag or several; real processes, real files."""

from __future__ import annotations

import csv
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from _waiting import wait_until
from mapval_ros.bag import messages as msgs
from mapval_ros.bag.convert import convert
from mapval_ros.bag.options import ConvertOptions
from mapval_ros.bag.salvage import rebuild_summary
from mapval_ros.synth.frame_files import PREDICTIONS_DIR
from mapval_ros.synth.generate import synthesize

#: validate's columns that hold numbers the two paths must agree on (everything but split and note).
NUMBERS = ("lat", "lon", "heading_deg", "ios", "iom", "dice", "tp_area_m2", "fp_area_m2", "fn_area_m2")
NUMBERS += ("map_area_m2", "occluded_map_area_m2", "visible_area_m2")
#: Everything a bag's row says about its frame (not which bag it came from).
FRAME_COLUMNS = ("index", "stamp", "frame", "city", *NUMBERS, "note", "level", "message", "alarm_level")
FRAME_COLUMNS += ("alarms_raised", "alarms_cleared")


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A synthetic drive of 9 frames with a false-positive stretch that raises and clears an alarm: the dataset,
    its map, and the bag ``mapval convert`` makes of it."""
    root = tmp_path_factory.mktemp("drive")
    dataset = root / "cityscapes"
    synthesize(dataset, frames=9, seed=5, size=(512, 256), errors="none*1,fp:16x4*3,none*5")
    convert(dataset, ConvertOptions(out=root / "bags", predictions=dataset / PREDICTIONS_DIR), progress=False)
    [bag] = (root / "bags").iterdir()
    return dataset, dataset / "town.osm", bag


def mapval(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mapval_ros", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def validate_bag(out: Path, *bags: Path, map_file: Path, extra: tuple[str, ...] = ()) -> tuple[int, list[dict], str]:
    args = [a for bag in bags for a in ("--bag", bag)]
    proc = mapval("validate", *args, "--map", map_file, "--out", out, *extra)
    assert "Traceback" not in proc.stderr, proc.stderr
    rows = list(csv.DictReader(out.open())) if out.exists() else []
    return proc.returncode, rows, proc.stderr


def frame_part(rows: list[dict]) -> list[tuple[str, ...]]:
    return [tuple(row[key] for key in FRAME_COLUMNS) for row in rows]


@pytest.fixture(scope="module")
def mcap_rows(drive: tuple[Path, Path, Path], tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    _, town, bag = drive
    code, rows, stderr = validate_bag(tmp_path_factory.mktemp("out") / "bag.csv", bag, map_file=town)
    assert code == 0 and stderr == "", stderr
    return rows


def test_a_converted_bag_gives_validate_datasets_numbers_and_names_its_frames(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    dataset, town, _ = drive
    out = tmp_path / "dataset.csv"
    proc = mapval(
        "validate", "--dataset", dataset, "--split", "val", "--map", town, "--predictions", dataset / PREDICTIONS_DIR,
        "--out", out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    expected = {row["frame"]: row for row in csv.DictReader(out.open())}
    assert [row["frame"] for row in mcap_rows] == sorted(expected)  # every frame, named, in bag order
    for row in mcap_rows:
        theirs = expected[row["frame"]]
        # Both validate each frame on the tile of its cell of the map's grid: the same numbers, to the digit.
        assert [row[key] for key in NUMBERS] == [theirs[key] for key in NUMBERS], row["frame"]
        assert row["city"] == theirs["city"] and row["level"] in ("OK", "WARN")
    assert [row["index"] for row in mcap_rows] == [str(i) for i in range(9)]
    # the false-positive stretch (frames 1-3) raises the IoS alarm at its third frame; five good frames clear it
    assert [(r["index"], r["alarms_raised"], r["alarms_cleared"]) for r in mcap_rows if r["alarms_raised"]] == [
        ("3", "false-positive road WARN", "")
    ]
    assert [r["index"] for r in mcap_rows if r["alarms_cleared"] == "false-positive road WARN"] == ["8"]
    assert [r["alarm_level"] for r in mcap_rows] == ["OK"] * 3 + ["WARN"] * 5 + ["OK"]
    assert mcap_rows[3]["message"].startswith("false-positive road: IoS ")


def test_the_same_bag_in_sqlite3_and_ros1_gives_the_same_rows(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    _, town, bag = drive
    sqlite, ros1 = tmp_path / "drive_sqlite", tmp_path / "drive.bag"
    for dst, extra in ((sqlite, ["--dst-storage", "sqlite3"]), (ros1, ["--dst-typestore", "ros1_noetic"])):
        proc = subprocess.run(["rosbags-convert", "--src", str(bag), "--dst", str(dst), *extra], capture_output=True)
        assert proc.returncode == 0, proc.stderr
    for converted in (sqlite, ros1):
        code, rows, stderr = validate_bag(tmp_path / f"{converted.name}.csv", converted, map_file=town)
        assert code == 0 and stderr == "", stderr
        assert frame_part(rows) == frame_part(mcap_rows) and {r["bag"] for r in rows} == {converted.stem}
    # without its metadata.yaml (a recorder that died writes none) the database is read alone, and that is said
    (sqlite / "metadata.yaml").unlink()
    code, rows, stderr = validate_bag(tmp_path / "no_metadata.csv", sqlite, map_file=town)
    assert code == 3 and frame_part(rows) == frame_part(mcap_rows)
    assert stderr.count("\n") == 1 and "incomplete: no metadata.yaml" in stderr
    # a message that does not deserialise (here a heading cut to 3 bytes) is skipped and counted, as the node drops
    # a malformed message; its frame has no heading and says so
    with sqlite3.connect(next(sqlite.glob("*.db3"))) as db:
        db.execute(
            "UPDATE messages SET data = x'000100' WHERE id = (SELECT messages.id FROM messages JOIN topics ON "
            "topic_id = topics.id WHERE topics.name = '/gps/heading' ORDER BY timestamp LIMIT 1 OFFSET 4)"
        )
    code, rows, stderr = validate_bag(tmp_path / "bad_message.csv", sqlite, map_file=town)
    assert code == 3 and "1 message(s) that do not deserialise skipped" in stderr and stderr.count("\n") == 1
    assert rows[4]["level"] == "WARN" and rows[4]["message"].startswith("no pose for the frame: heading: ")
    assert frame_part(rows[:4]) == frame_part(mcap_rows[:4]) and len(rows) == 9


def test_a_bag_cut_short_is_read_up_to_its_last_whole_chunk(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    """A recorder killed mid-write: no summary, no footer, half a chunk, no metadata.yaml."""
    _, town, bag = drive
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (bag / f"{bag.name}.mcap").read_bytes()
    salvaged = rebuild_summary(bag / f"{bag.name}.mcap")
    assert salvaged.lost_bytes == 0 and salvaged.chunks == len(salvaged.file.chunks) >= 3
    last = salvaged.file.chunks[-1]
    half = last.chunk_length // 2
    (cut / f"{bag.name}.mcap").write_bytes(data[: last.chunk_start_offset + half])
    code, rows, stderr = validate_bag(tmp_path / "cut.csv", cut, map_file=town)
    assert code == 3 and stderr.count("\n") == 1, stderr
    assert f"has no summary (cut short): {salvaged.chunks - 1} chunks read" in stderr
    assert f"the last {half} bytes (a record cut off) unreadable" in stderr
    before = [row for row in mcap_rows if int(row["stamp"].split(".")[0]) * 10**9 < last.message_start_time]
    assert 0 < len(rows) == len(before) < 9 and frame_part(rows) == frame_part(before)


def test_segmentation_as_png_compressed_images_gives_the_same_rows(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    from rosbags.rosbag2 import Reader, Writer

    _, town, bag = drive
    png = tmp_path / "png"
    with Reader(bag) as reader, Writer(png, version=9) as writer:
        out = {}
        for c in reader.connections:
            compress = c.topic == "/segmentation/prediction"
            msgtype = msgs.COMPRESSED_IMAGE if compress else c.msgtype
            out[c.id] = writer.add_connection(c.topic, msgtype, typestore=msgs.TYPESTORE), compress
        for c, ns, data in reader.messages():
            connection, compress = out[c.id]
            if compress:
                image = msgs.TYPESTORE.deserialize_cdr(data, c.msgtype)
                ok, encoded = cv2.imencode(".png", image.data.reshape(image.height, image.width))
                assert ok
                message = msgs.CompressedImage(image.header, "mono8; png compressed mono8", encoded.reshape(-1))
                data = msgs.serialize(message)
            writer.write(connection, ns, bytes(data))
    code, rows, stderr = validate_bag(tmp_path / "png.csv", png, map_file=town)
    assert code == 0 and stderr == "", stderr
    assert frame_part(rows) == frame_part(mcap_rows)


def test_several_bags_with_workers_one_row_per_frame_with_its_bag_and_a_timeline(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    _, town, bag = drive
    folder = tmp_path / "drives"
    for name in ("monday", "tuesday"):
        shutil.copytree(bag, folder / name)
    timeline, overlays = tmp_path / "timeline.png", tmp_path / "overlays"
    code, rows, stderr = validate_bag(
        tmp_path / "all.csv", folder, map_file=town,
        extra=("--workers", "2", "--timeline", str(timeline), "--overlays", str(overlays)),
    )  # fmt: skip
    assert code == 0 and stderr == "", stderr
    assert [r["bag"] for r in rows] == ["monday"] * 9 + ["tuesday"] * 9
    assert frame_part(rows[:9]) == frame_part(mcap_rows) == frame_part(rows[9:])
    image = cv2.imread(str(timeline))
    assert image is not None and image.shape[0] > 2 * 200  # one panel per bag
    assert len(list(overlays.glob("*_bev.png"))) == len(list(overlays.glob("*_camera.png"))) == 9  # named by frame


def test_user_mistakes_are_one_line_exit_2(drive: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, town, bag = drive
    cases = {
        ("--bag", tmp_path / "nowhere"): "not a bag",
        ("--bag", bag, "--topic", "segmentation=/seg"): (
            "no topic /seg (its image topics: /camera/image_raw, /segmentation/ground_truth, /segmentation/prediction);"
            " choose one with --topic segmentation=NAME"
        ),
        ("--bag", bag, "--topic", "lidar=/points"): "unknown topic key lidar",
        ("--bag", bag, "--bev", "5,40,18,0.2"): "--bev is the node's bev.*: set it in --params-file",
        (
            "--bag",
            bag,
            "--edge-tolerance",
            "1",
        ): "--edge-tolerance is the node's edge_tolerance: set it in --params-file",
        (
            "--bag",
            bag,
            "--coverage-radius",
            "20",
        ): "--coverage-radius is the node's coverage_radius_m: set it in --params-file",
        ("--bag", bag, "--split", "val"): "--split applies to --dataset, not to --bag",
        ("--split", "val"): "give --dataset ROOT --split SPLIT, or --bag PATH",
    }
    params = tmp_path / "params.yaml"
    params.write_text("mapval_validator:\n  ros__parameters:\n    alarms:\n      ios_wran: 0.9\n")
    cases[("--bag", bag, "--params-file", params)] = (
        "unknown parameter 'alarms.ios_wran'; did you mean alarms.ios_warn?"
    )
    for args, expected in cases.items():
        proc = mapval("validate", *args, "--map", town, "--out", tmp_path / "x.csv")
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and expected in proc.stderr, (args, proc.stderr)
        assert not (tmp_path / "x.csv").exists()


def test_a_thresholds_file_changes_the_alarms(drive: tuple[Path, Path, Path], tmp_path: Path) -> None:
    """``--params-file`` as the node takes it: a study's thresholds.yaml (here: IoS warns only below 0.5)."""
    _, town, bag = drive
    params = tmp_path / "thresholds.yaml"
    params.write_text("mapval_validator:\n  ros__parameters:\n    alarms:\n      ios_warn: 0.5\n      ios_error: 0.4\n")
    code, rows, stderr = validate_bag(tmp_path / "t.csv", bag, map_file=town, extra=("--params-file", str(params)))
    assert code == 0 and stderr == ""
    assert not any(r["alarms_raised"] for r in rows) and {r["alarm_level"] for r in rows} == {"OK"}


def test_sigterm_keeps_the_frames_validated_and_says_so(
    drive: tuple[Path, Path, Path], mcap_rows: list[dict], tmp_path: Path
) -> None:
    """Stopped after the first overlays are written (the event that frames are being validated)."""
    _, town, bag = drive
    folder, overlays, out = tmp_path / "drives", tmp_path / "overlays", tmp_path / "stopped.csv"
    for i in range(8):
        shutil.copytree(bag, folder / f"day{i}")
    process = subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", "validate", "--bag", str(folder), "--map", str(town), "--out", str(out),
         "--overlays", str(overlays), "--workers", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    wait_until(lambda: any(overlays.glob("*_camera.png")), "the first frame's overlays", process=process)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGTERM and stderr.count("\n") == 1, stderr
    rows = list(csv.DictReader(out.open()))
    assert f"stopped by SIGTERM: {out} holds the {len(rows)} frames validated" in stderr
    assert 0 < len(rows) < 8 * 9 and frame_part(rows[: min(len(rows), 9)]) == frame_part(mcap_rows[: len(rows)])
