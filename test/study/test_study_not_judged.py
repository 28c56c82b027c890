"""Frames with no map road near their pose (before correction) are measured but not judged: not reported, not fit.

The clean drive studied with a coverage radius of 2 m, so that the GPS fixes (3 m noise) of some of its frames
have no mapped centreline that near: the predicate worked out here from each frame's vehicle JSON and the map it
was judged on (the given map, and in each held-out fold the map repaired without it).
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
from mapval_ros.geo import GeoPose
from mapval_ros.map import open_map
from mapval_ros.study.calibration import ALARM_METRICS, calibrate

RADIUS_M = 2.0


@pytest.fixture(scope="module")
def narrow_report(clean: Generated, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("not_judged") / "report"
    assert main(clean.study_args(out, "--examples", "0", "--coverage-radius", str(RADIUS_M))) == 0
    return out


def _far_from(map_file: Path, fixes: dict[str, GeoPose]) -> set[str]:
    """The frames whose GPS fix has no centreline of ``map_file`` within :data:`RADIUS_M` (worked from the files)."""
    source = open_map(map_file)
    far = set()
    for frame, fix in fixes.items():
        tile = source.tile(fix.lat, fix.lon, 100.0)
        x, y = tile.to_local(fix.lat, fix.lon)
        if len(tile.segments) == 0 or tile.segments.distance_to(float(x), float(y)).min() > RADIUS_M:
            far.add(frame)
    return far


def _records(path: Path) -> dict[str, dict]:
    return {r["frame"]: r for r in map(json.loads, path.read_text().splitlines()[1:]) if r["dropped"] == "no"}


def test_frames_far_from_every_mapped_road_are_measured_but_not_judged(narrow_report: Path, clean: Generated) -> None:
    given = _records(narrow_report / "frames.jsonl")
    fixes = {f: read_vehicle(next(clean.root.rglob(f"{f}_vehicle.json"))).pose for f in given}
    # Each pass on its own map: the map as given, and each fold on the map repaired without it.
    passes = [(narrow_report / "frames.jsonl", clean.map_file)]
    passes += [(f / "frames.jsonl", f / "repaired.osm") for f in sorted((narrow_report / "repaired").iterdir())]
    judged_again = {}
    for records, map_file in passes:
        mine = _records(records)
        far = _far_from(map_file, {f: fixes[f] for f in mine})
        assert {f for f, r in mine.items() if r["not_judged"]} == far, records
        assert all(
            r["not_judged"].startswith("not judged: the map has no road within 2 m of")
            for f, r in mine.items()
            if f in far
        )
        if map_file != clean.map_file:
            judged_again |= mine
    with (narrow_report / "frames.csv").open(newline="") as f:
        studied = [r for r in csv.DictReader(f) if r["dropped"] == "no"]  # the second pass, on the folds' maps
    far = {r["frame"] for r in studied if judged_again[r["frame"]]["not_judged"]}
    assert 0 < len(far) < len(studied) - 5
    for r in studied:
        assert bool(r["not_judged"]) == (r["frame"] in far), r["frame"]
        assert r["dice_gt"] not in ("", "nan")  # measured all the same (the map repair learns from them)
        assert (r["reported"] == "" and r["reported_warn"] == "") == (r["frame"] in far)
    summary = json.loads((narrow_report / "summary.json").read_text())
    assert summary["frames"]["not_judged"] == len(far)
    assert {u["frame"] for u in summary["not_judged"]} == far
    assert all(rates["studied"]["frames"] == len(studied) - len(far) for rates in summary["rates"].values())
    text = (narrow_report / "report.md").read_text()
    assert "Frames measured but not judged" in text and all(f"- {frame}: not judged" in text for frame in far)


def test_the_thresholds_are_fit_on_the_judged_frames_only(narrow_report: Path) -> None:
    """On the frames judged on the folds' maps, as without the radius (test_calibration_held_out.py)."""
    folds = sorted((narrow_report / "repaired").glob("*/frames.jsonl"))
    assert all(json.loads(f.read_text().splitlines()[0])["options"]["coverage_radius"] == RADIUS_M for f in folds)
    records = [json.loads(line) for f in folds for line in f.read_text().splitlines()[1:]]
    records.sort(key=lambda r: r["frame"])
    judged = [r for r in records if r["dropped"] == "no" and not r["not_judged"]]
    fit = calibrate({m: np.array([r[f"{m}_gt"] for r in judged], dtype=float) for m in ALARM_METRICS}, 0.05)
    params = yaml.safe_load((narrow_report / "thresholds.yaml").read_text())["mapval_validator"]["ros__parameters"]
    assert {m: params["alarms"][f"{m}_error"] for m in ALARM_METRICS} == fit.thresholds
    assert params["coverage_radius_m"] == RADIUS_M  # the node leaves the same frames unjudged
    summary = json.loads((narrow_report / "summary.json").read_text())["false_alarms"]
    assert summary["frames"] == len(judged) < len([r for r in records if r["dropped"] == "no"])
    assert summary["ground_truth"]["false-alarm-rate"]["frames"] == len(judged)
