"""Generated frames over the real Lanelet2 map, through the commands as users run them: synth, validate,
localize, map render, map index."""

from __future__ import annotations

import contextlib
import csv
import io
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from _commands import mapval
from mapval_ros.geo import LocalFrame, compass_to_yaw
from mapval_ros.map import open_map
from mapval_ros.map.render import ROAD
from mapval_ros.synth.truth import read_truth


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as f:
        return {row["frame"]: row for row in csv.DictReader(f)}


def _synth(lanelet2_map: Path, root: Path, seed: int, *extra: object) -> None:
    """Four 1024×512 frames over the map into ``root``."""
    mapval("synth", "--map", lanelet2_map, "--out", root, "--frames", 4, "--seed", seed, "--size", "1024x512", *extra)


@pytest.fixture(scope="module")
def lanes(lanelet2_map: Path, tmp_path_factory) -> Path:
    """Four frames over the example map with the default error schedule (fp, fn, none, fp), no GPS noise."""
    root = tmp_path_factory.mktemp("lanes")
    _synth(lanelet2_map, root, 4)
    return root


@pytest.fixture(scope="module")
def noisy_lanes(lanelet2_map: Path, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("noisy_lanes")
    _synth(lanelet2_map, root, 5, "--gps-noise", 2, "--heading-noise", 2, "--errors", "none")
    return root


@pytest.fixture(scope="module")
def validated(lanes: Path, lanelet2_map: Path, tmp_path_factory) -> dict[str, tuple[Path, str]]:
    """``validate`` on the lanes, once for the tests that read it: ``gt`` the ground truth (the map's format
    named), ``pred`` the predictions (the format found from the file); each its CSV and what it printed."""
    out = tmp_path_factory.mktemp("validated")
    common = ("--dataset", lanes, "--split", "val", "--map", lanelet2_map)
    runs = {"gt": ("--map-format", "lanelet2"), "pred": ("--predictions", lanes / "predictions")}
    found = {}
    for name, extra in runs.items():
        with contextlib.redirect_stdout(io.StringIO()) as printed:
            mapval("validate", *common, *extra, "--out", out / f"{name}.csv")
        found[name] = (out / f"{name}.csv", printed.getvalue())
    return found


def test_synth_places_its_frames_on_the_lanelets(lanes: Path, lanelet2_map: Path) -> None:
    truth = read_truth(lanes)
    assert len(truth) == 4 and {f["city"] for f in truth.values()} == {"mapping"}
    source = open_map(lanelet2_map)
    for frame in truth.values():
        tile = source.tile(frame["true_lat"], frame["true_lon"], 30.0)
        assert len(tile) > 0 and tile.road_area().contains(shapely.Point(0.0, 0.0)), frame["name"]
        assert 1.0 < frame["road_width_m"] < 10.0  # a lanelet's width, not a street's


def test_ground_truth_at_the_true_pose_gives_dice_near_1(validated) -> None:
    out, printed = validated["gt"]
    assert "4 frames validated, 0 skipped" in printed
    for row in _rows(out).values():
        assert float(row["dice"]) >= 0.98 and float(row["ios"]) >= 0.98 and float(row["iom"]) >= 0.98, row
        assert float(row["visible_area_m2"]) > 200.0 and row["note"] == ""


def test_predictions_show_the_injected_errors(lanes: Path, validated) -> None:
    gt, pred, truth = _rows(validated["gt"][0]), _rows(validated["pred"][0]), read_truth(lanes)
    for name, frame in truth.items():
        injected = sum(e["area_m2"] for e in frame["errors"])
        kinds = {e["kind"] for e in frame["errors"]}
        fp_added = float(pred[name]["fp_area_m2"]) - float(gt[name]["fp_area_m2"])
        fn_added = float(pred[name]["fn_area_m2"]) - float(gt[name]["fn_area_m2"])
        if kinds == {"fp"}:
            assert fp_added == pytest.approx(injected, abs=0.5) and float(pred[name]["ios"]) < float(gt[name]["ios"])
        elif kinds == {"fn"}:
            assert fn_added == pytest.approx(injected, abs=0.5) and float(pred[name]["iom"]) < float(gt[name]["iom"])
        else:
            assert pred[name]["dice"] == gt[name]["dice"]
    assert {e["kind"] for f in truth.values() for e in f["errors"]} == {"fp", "fn"}


def test_localize_corrects_the_gps_across_the_lane(
    noisy_lanes: Path, lanelet2_map: Path, tmp_path: Path, capsys
) -> None:
    """The lateral position and the heading come back to the truth; along a straight lane the map cannot tell."""
    poses = tmp_path / "poses.csv"
    mapval("localize", "--dataset", noisy_lanes, "--split", "val", "--map", lanelet2_map, "--out", poses)
    assert "4 of 4 frames corrected" in capsys.readouterr().out
    truth = read_truth(noisy_lanes)
    for name, row in _rows(poses).items():
        frame = truth[name]
        assert float(row["dice_after"]) >= float(row["dice_before"]) and float(row["dice_after"]) > 0.95, row
        local = LocalFrame(frame["true_lat"], frame["true_lon"])
        yaw = compass_to_yaw(frame["true_heading_deg"])
        x, y = (float(v) for v in local.to_local(float(row["lat"]), float(row["lon"])))
        gx, gy = (float(v) for v in local.to_local(float(row["gps_lat"]), float(row["gps_lon"])))
        across, gps_across = -x * math.sin(yaw) + y * math.cos(yaw), -gx * math.sin(yaw) + gy * math.cos(yaw)
        assert abs(across) < 0.3 and abs(across) <= abs(gps_across) + 0.05, (name, across, gps_across)
        heading_error = (float(row["heading_deg"]) - frame["true_heading_deg"] + 180.0) % 360.0 - 180.0
        assert abs(heading_error) < 0.5, (name, heading_error)


def test_map_render_draws_the_lanelets(lanelet2_map: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "lanes.png"
    # On the four-lane highway at the map's east end, heading along it.
    at = ("--lat", "49.00834216", "--lon", "8.45855119", "--heading", 219)
    mapval("map", "render", lanelet2_map, *at, "--radius", 60, "--size", 400, "-o", out)
    assert "heading 219.0 deg up" in capsys.readouterr().out
    image = cv2.imread(str(out))
    road = np.all(image == ROAD, axis=2)
    assert road[200, 190:210].any() and road.mean() > 0.05
    assert not road[200, :100].any() and not road[200, 300:].any()  # the highway is 14 m wide, 120 m across


def test_index_of_the_lanelet2_map_validates_the_same(lanes: Path, lanelet2_map: Path, validated, tmp_path) -> None:
    index = tmp_path / "lanes.sqlite"
    mapval("map", "index", lanelet2_map, "-o", index)
    from_index = tmp_path / "index.csv"
    frames = ("--dataset", lanes, "--split", "val", "--predictions", lanes / "predictions")
    mapval("validate", *frames, "--map", index, "--out", from_index)
    assert _rows(validated["pred"][0]) == _rows(from_index)
