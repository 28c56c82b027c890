"""``mapval validate`` end to end on generated datasets (the town and every real OSM extract) and bad input."""

import argparse
import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mapval_ros.cli import main
from mapval_ros.cli.dataset_args import (
    add_coverage_radius_option,
    checked_coverage_radius,
    checked_edge_tolerance,
    coverage_radius,
)
from mapval_ros.cli.validate_cmd import COLUMNS
from mapval_ros.dataset import VehicleState, write_vehicle
from mapval_ros.errors import ConfigError
from mapval_ros.map import open_map
from mapval_ros.runtime.settings import check_value, defaults
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.truth import read_truth

OSM_EXTRACTS = [
    "darmstadt-luisenplatz.osm.pbf",
    "darmstadt-bismarckstr.osm.pbf",
    "darmstadt-komponistenviertel.osm.pbf",
    "darmstadt-hbf.osm",
    "berlin-miraustr.osm.pbf",
    "hamburg-hafen.osm.pbf",
    "frankfurt-kreuz.osm.pbf",
]


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == COLUMNS
        return {row["frame"]: row for row in reader}


def _frames(dataset: Path, map_file: Path | None = None) -> list[str]:
    """The arguments that choose the frames: split val of ``dataset``, against ``map_file`` (default its town)."""
    return ["--dataset", str(dataset), "--split", "val", "--map", str(map_file or dataset / "town.osm")]


def _validate(capsys, *args: str) -> tuple[int, str, str]:
    code = main(["validate", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def town_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("town")
    synthesize(root, frames=3, seed=1, size=(1024, 512))
    return root


def test_ground_truth_at_the_true_pose_scores_high(town_root, tmp_path, capsys):
    out = tmp_path / "gt.csv"
    code, stdout, _ = _validate(capsys, *_frames(town_root), "--out", str(out))
    assert code == 0 and "3 frames validated, 0 skipped" in stdout
    rows = _rows(out)
    truth = read_truth(town_root)
    assert sorted(rows) == sorted(truth)
    for name, row in rows.items():
        assert float(row["dice"]) >= 0.98, row
        assert float(row["ios"]) >= 0.98 and float(row["iom"]) >= 0.98
        assert float(row["visible_area_m2"]) > 200.0
        # Without GPS noise the pose written (and read back) is the true pose.
        assert float(row["lat"]) == pytest.approx(truth[name]["true_lat"], abs=1e-8)
        assert float(row["heading_deg"]) == pytest.approx(truth[name]["true_heading_deg"], abs=1e-3)
        assert row["split"] == "val" and row["city"] == "darmstadt" and row["note"] == ""
    # With a map-edge tolerance the cells along the map's edges no longer count: no frame scores lower.
    tolerant = tmp_path / "tolerant.csv"
    assert _validate(capsys, *_frames(town_root), "--edge-tolerance", "0.5", "--out", str(tolerant))[0] == 0
    for name, row in _rows(tolerant).items():
        assert (
            float(row["fp_area_m2"]) <= float(rows[name]["fp_area_m2"])
            and row["tp_area_m2"] == rows[name]["tp_area_m2"]
        )
        assert float(row["dice"]) >= float(rows[name]["dice"])


def test_predictions_show_the_injected_errors(town_root, tmp_path, capsys):
    gt_csv, pred_csv = tmp_path / "gt.csv", tmp_path / "pred.csv"
    common = _frames(town_root)
    assert _validate(capsys, *common, "--out", str(gt_csv))[0] == 0
    assert _validate(capsys, *common, "--predictions", str(town_root / "predictions"), "--out", str(pred_csv))[0] == 0
    gt, pred = _rows(gt_csv), _rows(pred_csv)
    kinds = set()
    for name, record in read_truth(town_root).items():
        g, p = gt[name], pred[name]
        if not record["errors"]:
            assert p["dice"] == g["dice"]
            continue
        (error,) = record["errors"]
        kinds.add(error["kind"])
        area = error["area_m2"]
        fp_added = float(p["fp_area_m2"]) - float(g["fp_area_m2"])
        fn_added = float(p["fn_area_m2"]) - float(g["fn_area_m2"])
        tp = float(g["tp_area_m2"])
        if error["kind"] == "fp":
            # The BEV counts the injected area (within 5 % or half a square metre) as false-positive road,
            # and IoS falls by the injected area ratio.
            assert fp_added == pytest.approx(area, rel=0.05, abs=0.5)
            assert abs(fn_added) < 0.2
            expected = tp / (tp + float(g["fp_area_m2"]) + area)
            assert float(p["ios"]) == pytest.approx(expected, abs=0.02)
            assert float(p["ios"]) < float(g["ios"]) - 0.02
            assert float(p["iom"]) == pytest.approx(float(g["iom"]), abs=0.005)
        else:
            assert fn_added == pytest.approx(area, rel=0.05, abs=0.5)
            assert abs(fp_added) < 0.2
            map_free = tp + float(g["fn_area_m2"])
            assert float(p["iom"]) == pytest.approx((tp - area) / map_free, abs=0.02)
            assert float(p["iom"]) < float(g["iom"]) - 0.02
            assert float(p["ios"]) == pytest.approx(float(g["ios"]), abs=0.005)
    assert kinds == {"fp", "fn"}


def test_gps_noise_lowers_dice(tmp_path, capsys):
    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    synthesize(clean, frames=3, seed=5, size=(512, 256))
    synthesize(noisy, frames=3, seed=5, size=(512, 256), gps_noise_m=3.0, heading_noise_deg=3.0)
    for root in (clean, noisy):
        assert _validate(capsys, *_frames(root), "--out", str(root / "m.csv"))[0] == 0
    a, b = _rows(clean / "m.csv"), _rows(noisy / "m.csv")
    dice_clean = np.array([float(a[k]["dice"]) for k in sorted(a)])
    dice_noisy = np.array([float(b[k]["dice"]) for k in sorted(a)])
    assert (dice_clean >= 0.97).all()
    assert (dice_noisy <= dice_clean + 1e-9).all() and dice_noisy.mean() < dice_clean.mean() - 0.05


@pytest.mark.parametrize("extract", OSM_EXTRACTS)
def test_generated_dataset_on_real_extract(osm_dir, tmp_path, capsys, extract):
    path = osm_dir / extract
    if not path.is_file():
        pytest.skip(f"{path} not present")
    root = tmp_path / "ds"
    frames = synthesize(root, map_path=path, frames=2, seed=11, size=(512, 256))
    assert frames[0].city == extract.split("-")[0]
    out = tmp_path / "m.csv"
    code, stdout, _ = _validate(
        capsys, *_frames(root, path), "--predictions", str(root / "predictions"), "--out", str(out)
    )
    assert code == 0
    gt_out = tmp_path / "gt.csv"
    assert _validate(capsys, *_frames(root, path), "--out", str(gt_out))[0] == 0
    gt, pred = _rows(gt_out), _rows(out)
    for frame in frames:
        assert float(gt[frame.name]["dice"]) >= 0.95, (extract, gt[frame.name])
    # Frame 0 carries a false positive, frame 1 a false negative (the kinds cycle fp, fn, none).
    assert float(pred[frames[0].name]["ios"]) < float(gt[frames[0].name]["ios"])
    assert float(pred[frames[1].name]["iom"]) < float(gt[frames[1].name]["iom"])


def test_overlays_bev_and_roi_options(town_root, tmp_path, capsys):
    common = [
        "--dataset",
        str(town_root),
        "--split",
        "val",
        "--city",
        "darmstadt",
        "--map",
        str(town_root / "town.osm"),
    ]
    overlays = tmp_path / "ov"
    assert _validate(capsys, *common, "--out", str(tmp_path / "a.csv"), "--overlays", str(overlays))[0] == 0
    names = sorted(read_truth(town_root))
    assert sorted(p.name for p in overlays.iterdir()) == sorted(
        f"{n}_{k}.png" for n in names for k in ("bev", "camera")
    )
    camera_view = cv2.imread(str(overlays / f"{names[0]}_camera.png"))
    assert camera_view.shape == (512, 1024, 3)
    # A narrower, shorter grid and an ROI of the left half both see less ground.
    assert _validate(capsys, *common, "--out", str(tmp_path / "b.csv"), "--bev", "5,20,6,0.25")[0] == 0
    roi = np.zeros((512, 1024), np.uint8)
    roi[:, :512] = 255
    cv2.imwrite(str(tmp_path / "roi.png"), roi)
    assert _validate(capsys, *common, "--out", str(tmp_path / "c.csv"), "--roi", str(tmp_path / "roi.png"))[0] == 0
    full, small, half = _rows(tmp_path / "a.csv"), _rows(tmp_path / "b.csv"), _rows(tmp_path / "c.csv")
    for name in names:
        assert float(small[name]["visible_area_m2"]) < 0.7 * float(full[name]["visible_area_m2"])
        assert float(half[name]["visible_area_m2"]) < 0.8 * float(full[name]["visible_area_m2"])


def test_missing_and_corrupt_files_skip_the_frame(town_root, tmp_path, capsys):
    root = tmp_path / "broken"
    shutil.copytree(town_root, root)
    names = sorted(read_truth(root))
    (root / "vehicle" / "val" / "darmstadt" / f"{names[0]}_vehicle.json").unlink()
    (root / "gtFine" / "val" / "darmstadt" / f"{names[1]}_gtFine_labelIds.png").write_bytes(b"\x89PNG\r\n\x1a\nbroken")
    out = tmp_path / "m.csv"
    code, stdout, err = _validate(capsys, *_frames(root), "--out", str(out))
    assert code == 0
    assert sorted(_rows(out)) == [names[2]]
    assert f"skipping {names[0]}: no vehicle JSON" in err
    assert f"skipping {names[1]}: " in err and "a PNG without its header" in err
    assert "skipped 2 of 3 frames" in err
    assert "1 frames validated, 2 skipped" in stdout
    # A prediction missing for one frame skips that frame only; a bad vehicle JSON names its file.
    (root / "predictions" / "darmstadt" / f"{names[2]}_pred_labelIds.png").unlink()
    (root / "vehicle" / "val" / "darmstadt" / f"{names[1]}_vehicle.json").write_text('{"gpsLatitude": 1}')
    code, _, err = _validate(capsys, *_frames(root), "--predictions", str(root / "predictions"), "--out", str(out))
    assert code == 2
    assert f"no prediction for {names[2]}" in err and f"{names[1]}_vehicle.json: vehicle JSON has no" in err
    assert err.strip().splitlines()[-1].startswith("mapval validate: error: no frame of split 'val' could be validated")


def test_a_frame_far_from_every_mapped_road_is_not_judged(town_root, tmp_path, capsys):
    """One frame's fix moved into a block of the town, 20-35 m from the nearest mapped centreline: its row says it
    is not judged (measured all the same, out of the dice median); with the radius widened past that, it is."""
    root = tmp_path / "moved"
    shutil.copytree(town_root, root)
    names = sorted(read_truth(root))
    source = open_map(root / "town.osm")
    lon0, lat0, lon1, lat1 = source.bbox
    tile = source.tile(0.5 * (lat0 + lat1), 0.5 * (lon0 + lon1), 800.0)
    grid = np.arange(-300.0, 301.0, 10.0)
    points = [(x, y, float(tile.segments.distance_to(x, y).min())) for x in grid for y in grid]
    x, y, distance = min((p for p in points if 20.0 < p[2] < 35.0), key=lambda p: abs(p[0]) + abs(p[1]))
    lat, lon = tile.frame.to_geodetic(x, y)
    write_vehicle(root / "vehicle" / "val" / "darmstadt" / f"{names[0]}_vehicle.json", VehicleState(
        float(lat), float(lon), 0.0, 0.0, 0.0, 20.0))  # fmt: skip
    out = tmp_path / "m.csv"
    code, stdout, _ = _validate(capsys, *_frames(root), "--out", str(out))
    assert code == 0 and "3 frames validated, 0 skipped, 1 not judged (no map road within 15 m)" in stdout
    rows = _rows(out)
    assert rows[names[0]]["note"].startswith("not judged: the map has no road within 15 m of the vehicle")
    assert rows[names[0]]["ios"] != "" and all(not rows[n]["note"].startswith("not judged") for n in names[1:])
    wide = str(math.ceil(distance + 1.0))
    code, stdout, _ = _validate(capsys, *_frames(root), "--coverage-radius", wide, "--out", str(out))
    assert code == 0 and "0 not judged" in stdout and not _rows(out)[names[0]]["note"].startswith("not judged")


@pytest.mark.parametrize(
    "change, message",
    [
        ({"--map": "missing.osm"}, "missing.osm: no such file"),
        ({"--dataset": "nowhere"}, "is not a directory"),
        ({"--split": "train"}, "split 'train' not in"),
        ({"--out": "no/such/dir/m.csv"}, "does not exist"),
        ({"--bev": "5,40,18"}, "XMIN,XMAX,HALFWIDTH,CELL"),
        ({"--bev": "5,40,18,0.3"}, "not a whole number"),
        ({"--label-encoding": "color"}, "applies to --predictions"),
        ({"--edge-tolerance": "-0.5"}, "--edge-tolerance must be a number of metres in [0, 5]"),
        ({"--coverage-radius": "60"}, "--coverage-radius must be a number of metres in [1, 50], got 60.0"),
    ],
)
def test_fatal_errors_exit_2_with_one_line(town_root, tmp_path, capsys, change, message):
    args = {
        "--dataset": str(town_root),
        "--split": "val",
        "--map": str(town_root / "town.osm"),
        "--out": str(tmp_path / "m.csv"),
    }
    for key, value in change.items():
        args[key] = (
            value
            if key in ("--split", "--bev", "--label-encoding", "--edge-tolerance", "--coverage-radius")
            else str(tmp_path / value)
        )
    argv = [x for kv in args.items() for x in kv]
    code, _, err = _validate(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mapval validate: error:") and message in lines[0]


_TOLERANCES = [-0.1, 5.01, 50.0, float("nan"), float("inf"), 0.0, 1.0, 5.0]
_RADII = [0.99, 50.01, float("nan"), 1.0, 15.0, 50.0]


@pytest.mark.parametrize(
    ("checked", "option", "parameter", "low", "high", "value"),
    [(checked_edge_tolerance, "--edge-tolerance", "edge_tolerance", 0.0, 5.0, v) for v in _TOLERANCES]
    + [(checked_coverage_radius, "--coverage-radius", "coverage_radius_m", 1.0, 50.0, v) for v in _RADII],
)
def test_the_command_line_and_the_node_take_the_same_values(checked, option, parameter, low, high, value):
    """A study's thresholds.yaml carries its tolerance and coverage radius to the node: one the study takes, the
    node must take."""
    try:
        taken = checked(value, option) == value
    except ConfigError:
        taken = False
    assert taken == (check_value(parameter, value) == "") == (low <= value <= high)


def test_an_omitted_coverage_radius_is_the_nodes_default_and_the_help_says_which():
    """The node's default comes from the shipped config/validator.yaml: the commands' default and their help text
    follow it, not a number written into the help."""
    parser = argparse.ArgumentParser()
    add_coverage_radius_option(parser, "a note")
    node = defaults()["coverage_radius_m"]
    assert coverage_radius(None) == node
    assert f"(default {node:g}, the node's; a note)" in " ".join(parser.format_help().split())


def test_entry_point_reports_a_missing_map_in_one_line(town_root, tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapval_ros",
            "validate",
            *_frames(town_root, tmp_path / "nope.osm.pbf"),
            "--out",
            str(tmp_path / "m.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"mapval validate: error: {tmp_path / 'nope.osm.pbf'}: no such file"]


def test_real_pseudo_gtfine_without_vehicle_data_is_skipped_clearly(cityscapes_dir, town_root, tmp_path, capsys):
    code, _, err = _validate(
        capsys, *_frames(cityscapes_dir / "pseudo_gtFine", town_root / "town.osm"), "--out", str(tmp_path / "m.csv")
    )
    assert code == 2
    assert "skipping frankfurt_000000_000294: no camera JSON" in err


def test_real_pidnet_colour_predictions_validate(cityscapes_dir, town_root, tmp_path, capsys):
    """The real 2048×1024 colour predictions through the CLI, with the real aachen calibration, a pose in the town."""
    root = tmp_path / "frankfurt"
    truth = next(iter(read_truth(town_root).values()))
    for name in ("frankfurt_000000_002196", "frankfurt_000000_003025"):
        cam = root / "camera" / "val" / "frankfurt" / f"{name}_camera.json"
        cam.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(cityscapes_dir / "camera" / "aachen_000001_000019_camera.json", cam)
        write_vehicle(
            root / "vehicle" / "val" / "frankfurt" / f"{name}_vehicle.json",
            VehicleState(truth["true_lat"], truth["true_lon"], truth["true_heading_deg"], 5.0, 0.0, 15.0),
        )
    out = tmp_path / "m.csv"
    code, stdout, _ = _validate(
        capsys,
        *_frames(root, town_root / "town.osm"),
        "--predictions",
        str(cityscapes_dir / "pidnet_predictions"),
        "--label-encoding",
        "color",
        "--out",
        str(out),
    )
    assert code == 0 and "2 frames validated" in stdout
    rows = _rows(out)
    for row in rows.values():
        # Real predictions see a real street, not the town_root: the numbers are defined and in range.
        assert 0.0 <= float(row["ios"]) <= 1.0 and float(row["visible_area_m2"]) > 100.0
        assert float(row["tp_area_m2"]) + float(row["fp_area_m2"]) > 50.0


def test_two_calibrations_in_one_split_get_one_validator_each(cityscapes_dir, tmp_path, capsys):
    """The hamburg calibration (pitch 0.05, z 1.18, y −0.1) beside the default aachen one: both score high."""
    root = tmp_path / "two"
    synthesize(root, frames=2, seed=7, size=(512, 256))
    code = main(
        [
            "synth",
            "--map",
            str(root / "town.osm"),
            "--out",
            str(root),
            "--city",
            "hamburg",
            "--frames",
            "2",
            "--seed",
            "8",
            "--size",
            "512x256",
            "--camera",
            str(cityscapes_dir / "camera" / "hamburg_000000_046078_camera.json"),
        ]
    )
    assert code == 0
    capsys.readouterr()
    hamburg = json.loads((root / "camera" / "val" / "hamburg" / "hamburg_000000_000019_camera.json").read_text())
    assert hamburg["extrinsic"]["pitch"] == 0.05 and hamburg["intrinsic"]["u0"] == 1048.64
    code, stdout, _ = _validate(capsys, *_frames(root), "--out", str(tmp_path / "m.csv"))
    assert code == 0 and "4 frames validated" in stdout and "2 calibration(s)" in stdout
    rows = _rows(tmp_path / "m.csv")
    assert sorted({r["city"] for r in rows.values()}) == ["darmstadt", "hamburg"]
    assert all(float(r["dice"]) >= 0.97 for r in rows.values()), rows
