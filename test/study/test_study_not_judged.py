"""Frames with no map road near their pose (before correction) are measured but not judged: not reported, not fit.

The clean drive studied with a coverage radius of 2 m, so that the GPS fixes (3 m noise) of some of its frames
have no mapped centreline that near: the predicate worked out here from each frame's vehicle JSON and the map.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from _study import Generated
from mapval_ros.cli import main
from mapval_ros.dataset import read_vehicle
from mapval_ros.map import open_map
from mapval_ros.study.calibration import ALARM_METRICS, calibrate

RADIUS_M = 2.0


@pytest.fixture(scope="module")
def narrow_report(clean: Generated, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("not_judged") / "report"
    args = clean.study_args(out, "--no-repair", "--examples", "0", "--coverage-radius", str(RADIUS_M))
    assert main(args) == 0
    return out


def _far_from_the_map(clean: Generated, frame: str) -> bool:
    """The GPS fix of ``frame`` has no map centreline within :data:`RADIUS_M` (worked from the files)."""
    vehicle = next(clean.root.rglob(f"{frame}_vehicle.json"))
    fix = read_vehicle(vehicle).pose
    tile = open_map(clean.map_file).tile(fix.lat, fix.lon, 100.0)
    x, y = tile.to_local(fix.lat, fix.lon)
    return bool(tile.segments.distance_to(float(x), float(y)).min() > RADIUS_M)


def test_frames_far_from_every_mapped_road_are_measured_but_not_judged(narrow_report: Path, clean: Generated) -> None:
    with (narrow_report / "frames.csv").open(newline="") as f:
        studied = [r for r in csv.DictReader(f) if r["dropped"] == "no"]
    far = {r["frame"] for r in studied if _far_from_the_map(clean, r["frame"])}
    assert 0 < len(far) < len(studied) - 5
    for r in studied:
        assert bool(r["not_judged"]) == (r["frame"] in far), r["frame"]
        assert r["dice_gt"] not in ("", "nan")  # measured all the same (the map repair learns from them)
        if r["frame"] in far:
            assert r["not_judged"].startswith("not judged: the map has no road within 2 m of the vehicle")
            assert r["reported"] == "" and r["reported_warn"] == ""
        else:
            assert r["reported"] and r["reported_warn"]
    summary = json.loads((narrow_report / "summary.json").read_text())
    assert summary["frames"]["not_judged"] == len(far)
    assert {u["frame"] for u in summary["not_judged"]} == far
    assert all(rates["studied"]["frames"] == len(studied) - len(far) for rates in summary["rates"].values())
    text = (narrow_report / "report.md").read_text()
    assert "Frames measured but not judged" in text and all(f"- {frame}: not judged" in text for frame in far)


def test_the_thresholds_are_fit_on_the_judged_frames_only(narrow_report: Path) -> None:
    lines = (narrow_report / "frames.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["options"]["coverage_radius"] == RADIUS_M
    records = [json.loads(line) for line in lines[1:]]
    judged = [r for r in records if r["dropped"] == "no" and not r["not_judged"]]
    fit = calibrate({m: np.array([r[f"{m}_gt"] for r in judged], dtype=float) for m in ALARM_METRICS}, 0.05)
    params = yaml.safe_load((narrow_report / "thresholds.yaml").read_text())["mapval_validator"]["ros__parameters"]
    assert {m: params["alarms"][f"{m}_error"] for m in ALARM_METRICS} == fit.thresholds
    assert params["coverage_radius_m"] == RADIUS_M  # the node leaves the same frames unjudged
    summary = json.loads((narrow_report / "summary.json").read_text())["false_alarms"]
    assert summary["frames"] == len(judged) < len([r for r in records if r["dropped"] == "no"])
    assert summary["ground_truth"]["false-alarm-rate"]["frames"] == len(judged)
