"""``mapval study`` end to end on a clean map: cleaning, reporting, outputs, and pixel scores against the generator."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np
import shapely
import yaml

from _study import GROUND_FRAMES, Generated
from mapval_ros.dataset import read_label_png
from mapval_ros.geo import GeoPose
from mapval_ros.map import open_map
from mapval_ros.study.classify import REPORTED
from mapval_ros.study.report import CSV_COLUMNS
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.camera import CameraModel
from mapval_ros.validation.validator import FrameValidator

OUTPUTS = (
    "report.md",
    "frames.csv",
    "summary.json",
    "thresholds.yaml",
    "frames.jsonl",
    "roads.csv",
    "dice_correction.png",
    "metric_boxes.png",
    "relative_count.png",
    "precision_recall.png",
)


def rows(report: Path) -> dict[str, dict[str, str]]:
    with (report / "frames.csv").open(newline="") as f:
        return {r["frame"]: r for r in csv.DictReader(f)}


def test_every_output_exists_and_every_png_decodes(clean_report: Path) -> None:
    for name in OUTPUTS:
        assert (clean_report / name).is_file(), name
    pngs = sorted(clean_report.glob("*.png"))
    assert any(p.name.startswith("example_") for p in pngs)
    for png in pngs:
        image = cv2.imread(str(png))
        assert image is not None and image.shape[0] > 100 and image.shape[1] > 100, png
    text = (clean_report / "report.md").read_text()
    for png in pngs:
        assert f"]({png.name})" in text, png.name  # inline in the report
    assert not list(clean_report.glob(".*.partial"))


def test_frames_csv_has_one_row_a_frame_with_the_issue_columns(clean_report: Path, clean: Generated) -> None:
    with (clean_report / "frames.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        table = list(reader)
    required = {
        "frame",
        "city",
        "dropped",
        "dice_before",
        "dice_gt",
        "ios_gt",
        "iom_gt",
        "dice_pred",
        "ios_pred",
        "iom_pred",
        "fp_area_m2",
        "fn_area_m2",
        "reported",
        "reported_warn",
    }
    assert required <= set(CSV_COLUMNS)
    assert [r["frame"] for r in table] == sorted(clean.truth)
    for r in table:
        if r["dropped"] == "no":
            assert r["reported"] in REPORTED and r["reported_warn"] in REPORTED


def test_frames_with_the_label_ground_are_dropped_counted_and_listed(clean_report: Path, clean: Generated) -> None:
    table = rows(clean_report)
    dropped = sorted(name for name, r in table.items() if r["dropped"] == "ground")
    assert dropped == sorted(f"darmstadt_{i:06d}_000019" for i in GROUND_FRAMES)
    summary = json.loads((clean_report / "summary.json").read_text())
    assert summary["frames"]["dropped_ground"] == len(GROUND_FRAMES)
    assert summary["dropped_ground"] == dropped
    report = (clean_report / "report.md").read_text()
    assert all(name in report for name in dropped)
    for name in dropped:
        assert table[name]["dice_gt"] == "" and table[name]["reported"] == ""


def test_the_correction_recovers_the_gps_error_on_a_clean_map(clean_report: Path) -> None:
    summary = json.loads((clean_report / "summary.json").read_text())
    assert summary["dice_after"]["mean"] > 0.97 and summary["dice_after"]["mean"] > summary["dice_before"]["mean"] + 0.2
    report = (clean_report / "report.md").read_text()
    b, a = summary["dice_before"], summary["dice_after"]
    assert f"{b['mean']:.2f} ± {b['std']:.2f} before, {a['mean']:.2f} ± {a['std']:.2f} after" in report


def test_injected_errors_are_reported_with_their_type_and_clean_predictions_are_not(
    clean_report: Path, clean: Generated
) -> None:
    """On the kept frames (the paper's analysis set) at the error thresholds: every injected error is reported with
    its type, no clean prediction is."""
    table = {n: r for n, r in rows(clean_report).items() if r["kept"] == "1"}
    fp, fn = clean.injected("fp") & set(table), clean.injected("fn") & set(table)
    clean_frames = set(table) - fp - fn
    assert len(fp) >= 3 and len(fn) >= 3 and len(clean_frames) >= 3
    assert {table[n]["reported"] for n in fp} == {"fp"}
    assert {table[n]["reported"] for n in fn} == {"fn"}
    assert {table[n]["reported"] for n in clean_frames} == {"none"}
    summary = json.loads((clean_report / "summary.json").read_text())
    rates = summary["rates"]["error"]["kept"]
    assert rates["detection_rate"] == 1.0 and rates["false_alarm_rate"] == 0.0


def test_thresholds_yaml_is_a_params_file_of_the_study_thresholds(clean_report: Path) -> None:
    params = yaml.safe_load((clean_report / "thresholds.yaml").read_text())["mapval_validator"]["ros__parameters"]
    summary = json.loads((clean_report / "summary.json").read_text())
    alarms = params["alarms"]
    for metric in ("ios", "iom", "dice"):
        assert alarms[f"{metric}_warn"] == summary["thresholds"]["warn"][metric]
        assert alarms[f"{metric}_error"] == summary["thresholds"]["error"][metric]
        assert 0.0 <= alarms[f"{metric}_error"] <= alarms[f"{metric}_warn"] <= 1.0
        box, paper = summary["boxes"]["gt"][metric], summary["threshold_sets"]["paper"]
        assert paper["warn"][metric] == round(box["q1"], 3)
        assert paper["error"][metric] == round(min(box["lower_whisker"], box["q1"]), 3)
    # The written (false-alarm-rate) error set alarms on at most 5 % of the ground truths, counted from frames.csv.
    studied = [r for r in rows(clean_report).values() if r["dropped"] == "no"]
    alarmed = [r for r in studied if any(float(r[f"{m}_gt"]) < alarms[f"{m}_error"] for m in ("ios", "iom", "dice"))]
    assert len(alarmed) <= 0.05 * len(studied)
    assert summary["false_alarms"]["ground_truth"]["false-alarm-rate"]["alarms"] == len(alarmed)
    assert params["occluders"] == "ground" and params["bev"] == {
        "x_min": 5.0,
        "x_max": 40.0,
        "half_width": 18.0,
        "cell": 0.2,
    }


def _cell_centres(grid: BevGrid, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    rows_, cols = np.indices(shape)
    return grid.x_max - (rows_ + 0.5) * grid.cell, grid.half_width - (cols + 0.5) * grid.cell


def test_pixel_precision_and_recall_agree_with_a_count_from_the_generators_truths(
    clean_report: Path, clean: Generated
) -> None:
    """True error cells counted here from the injected polygons (cell centres inside, ground of the wrong kind in
    the ground truth's BEV); identified cells from the prediction against the map at the study's pose, with its
    map-edge tolerance."""
    summary = json.loads((clean_report / "summary.json").read_text())
    table = rows(clean_report)
    source = open_map(clean.map_file)
    grid = BevGrid()
    hit = identified = true = 0
    for name, r in table.items():
        if r["dropped"] != "no" or r["kept"] != "1" or r["reported"] == "none":
            continue
        t = clean.truth[name]
        camera = CameraModel.from_json(clean.root / "camera" / "val" / "darmstadt" / f"{name}_camera.json")
        validator = FrameValidator(camera, (256, 128), grid, edge_tolerance=summary["inputs"]["edge_tolerance"])
        gt = read_label_png(clean.root / "gtFine" / "val" / "darmstadt" / f"{name}_gtFine_labelIds.png")
        pred = read_label_png(clean.root / t["prediction"])
        pose = GeoPose.from_compass(float(r["lat"]), float(r["lon"]), float(r["heading_deg"]))
        tile = source.tile(pose.lat, pose.lon, 100.0)
        result = validator.validate(pred, tile, pose)
        truth = validator.bev_frame(gt)
        x, y = _cell_centres(grid, truth.road.shape)
        inside = np.zeros(truth.road.shape, bool)
        for error in t["errors"]:
            inside |= shapely.contains_xy(shapely.Polygon(error["polygon_vehicle"]), x, y)
        wrong_kind = (truth.unoccluded & ~truth.road) if t["errors"][0]["kind"] == "fp" else truth.road
        truth_cells = inside & wrong_kind & result.frame.evaluated
        found = result.errors.fp | result.errors.fn
        hit += int(np.count_nonzero(found & truth_cells))
        identified += int(np.count_nonzero(found))
        true += int(np.count_nonzero(truth_cells))
    scores = summary["pixels"]["error"]["all"]
    assert identified > 0 and true > 0
    # Cells straddling a patch's edge count by their centre here and by the warped pixels in the study: a few %.
    assert math.isclose(scores["precision"], hit / identified, abs_tol=0.05), (scores, hit, identified)
    assert math.isclose(scores["recall"], hit / true, abs_tol=0.05), (scores, hit, true)
