"""``mapval localize``, ``mapval validate --poses/--correct`` and the poses.csv format."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from _commands import mapval
from mapval_ros.cli import main
from mapval_ros.errors import DatasetError
from mapval_ros.geo import GeoPose
from mapval_ros.localize.poses import COLUMNS, PoseFile, PosesWriter, read_poses
from mapval_ros.localize.result import NO_ROAD_IN_RADIUS, LocalizationResult


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as f:
        return {row["frame"]: row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def noisy_town(tmp_path_factory) -> Path:
    """Four frames in the generated town with Cityscapes-like GPS noise, written by ``mapval synth``."""
    root = tmp_path_factory.mktemp("noisy")
    mapval(
        "synth", "--out", root, "--frames", 4, "--seed", 2, "--gps-noise", 5, "--heading-noise", 4, "--size", "1024x512"
    )
    return root


def test_localize_then_validate_at_the_poses(noisy_town, tmp_path, capsys):
    root = noisy_town
    frames = ("--dataset", root, "--split", "val", "--map", root / "town.osm")
    poses = tmp_path / "poses.csv"
    mapval("localize", *frames, "--out", poses)
    assert "4 of 4 frames corrected" in capsys.readouterr().out
    rows = _rows(poses)
    assert len(rows) == 4
    assert list(next(iter(rows.values())))[:8] == list(COLUMNS[:8])
    for row in rows.values():
        assert row["corrected"] == "1" and row["method"] == "dense"
        assert float(row["dice_after"]) >= float(row["dice_before"])
        assert float(row["dice_after"]) > 0.95

    # The ground truth validated at the corrected poses scores what the correction reported.
    at_gps, at_poses, corrected = tmp_path / "gps.csv", tmp_path / "at_poses.csv", tmp_path / "corrected.csv"
    mapval("validate", *frames, "--out", at_gps)
    mapval("validate", *frames, "--out", at_poses, "--poses", poses)
    mapval("validate", *frames, "--out", corrected, "--correct")
    gps_rows, pose_rows, correct_rows = _rows(at_gps), _rows(at_poses), _rows(corrected)
    # Not to the last digit: validate cuts its own tiles (another local frame, micrometres apart), and a generated
    # scene's road edges can run exactly through a row of cell centres, which then tips either way (±0.003).
    for name, row in rows.items():
        assert float(pose_rows[name]["dice"]) == pytest.approx(float(row["dice_after"]), abs=0.005)
        assert float(gps_rows[name]["dice"]) == pytest.approx(float(row["dice_before"]), abs=0.005)
        assert correct_rows[name]["dice"] == pose_rows[name]["dice"]
        assert correct_rows[name]["shift_m"] == row["shift_m"]
        assert correct_rows[name]["lat"] == pose_rows[name]["lat"]

    # Predictions at the corrected poses: the same poses, other labels.
    preds = tmp_path / "preds.csv"
    mapval("validate", *frames, "--out", preds, "--poses", poses, "--predictions", root / "predictions")
    assert set(_rows(preds)) == set(rows)


def test_grid_method_and_radius_option(noisy_town, tmp_path, capsys):
    poses = tmp_path / "grid.csv"
    frames = ["--dataset", str(noisy_town), "--split", "val", "--map", str(noisy_town / "town.osm")]
    mapval("localize", *frames, "--method", "grid", "--search-radius", 20, "--out", poses)
    rows = _rows(poses)
    assert {row["method"] for row in rows.values()} == {"grid"}
    assert all(float(row["dice_after"]) > 0.9 for row in rows.values())
    capsys.readouterr()
    assert main(["localize", *frames, "--search-radius", "0", "--out", str(poses)]) == 2
    assert "--search-radius" in capsys.readouterr().err


def test_bad_pose_files_are_one_line_errors(noisy_town, tmp_path, capsys):
    base = ["validate", "--dataset", str(noisy_town), "--split", "val", "--map", str(noisy_town / "town.osm")]
    base += ["--out", str(tmp_path / "out.csv")]
    assert main(base + ["--poses", str(tmp_path / "missing.csv")]) == 2
    assert "cannot read poses file" in capsys.readouterr().err
    partial = tmp_path / "partial.csv"
    partial.write_text("frame,lat,lon,heading_deg\ndarmstadt_000000_000019,49.869,8.642,10.0\n")
    # Frames without a pose are skipped with a warning, the others validated.
    assert main(base + ["--poses", str(partial)]) == 0
    err = capsys.readouterr().err
    assert "no pose for darmstadt_000001_000019" in err and "skipped 3 of 4" in err
    with pytest.raises(SystemExit):
        main(base + ["--poses", str(partial), "--correct"])


def test_poses_file_round_trip_and_checks(tmp_path):
    gps = GeoPose.from_compass(49.87, 8.65, 30.0)
    moved = GeoPose.from_compass(49.87001, 8.65002, 31.5)
    good = LocalizationResult(
        True,
        "",
        "dense",
        gps,
        moved,
        shift_m=2.1,
        shift_along_m=0.5,
        shift_across_m=-2.0,
        heading_change_deg=-1.5,
        dice_before=0.4,
        dice_after=0.98,
        confidence=0.01,
        confidence_along=0.001,
        confidence_across=0.2,
        road_yaw=0.9,
        candidates=40000,
        time_s=0.012,
    )
    bad = LocalizationResult.not_corrected("dense", gps, NO_ROAD_IN_RADIUS, 0.1, 0.001)
    path = tmp_path / "poses.csv"
    with path.open("w", newline="") as f:
        writer = PosesWriter(f)
        writer.write("a_000000_000019", good)
        writer.write("b_000000_000019", bad)
    records = read_poses(path)
    a, b = records["a_000000_000019"], records["b_000000_000019"]
    assert a.corrected and not b.corrected
    assert a.pose.lat == pytest.approx(moved.lat, abs=1e-10) and a.pose.lon == pytest.approx(moved.lon, abs=1e-10)
    assert a.pose.heading_deg == pytest.approx(31.5, abs=1e-6)
    assert b.pose.lat == pytest.approx(gps.lat, abs=1e-10)  # uncorrected rows keep the GPS pose
    assert b.fields["reason"] == NO_ROAD_IN_RADIUS
    assert math.isnan(float(b.fields["confidence"]))
    assert float(a.fields["dice_after"]) == pytest.approx(0.98)

    class Ref:
        name = "a_000000_000019"

    assert PoseFile(path).pose(Ref()) == a.pose

    for text, message in [
        ("frame,lat,lon\nx,1,2\n", "missing column"),
        ("frame,lat,lon,heading_deg\nx,nan,2,3\n", "finite"),
        ("frame,lat,lon,heading_deg\nx,1,2,3\nx,1,2,3\n", "twice"),
        ("frame,lat,lon,heading_deg\nx,abc,2,3\n", "finite"),
    ]:
        path.write_text(text)
        with pytest.raises(DatasetError, match=message):
            read_poses(path)
