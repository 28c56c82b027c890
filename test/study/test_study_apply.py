"""Apply mode: the thresholds one drive's study learnt, judging a second drive over the same erroneous world."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
import yaml

from _study import Generated, erroneous_drive
from mapval_ros.cli import main
from mapval_ros.map.coverage import COVERAGE_RADIUS_M
from mapval_ros.study.threshold_sets import EDGE_TOLERANCE, RATE

METRICS = ("ios", "iom", "dice")


@pytest.fixture(scope="module")
def second_drive(tmp_path_factory, osm_dir: Path) -> Generated:
    """Another drive (seed 15) over the world of the ``erroneous`` dataset (its seed 5 as the world seed)."""
    return erroneous_drive(tmp_path_factory.mktemp("second_drive"), osm_dir, frames=12, seed=15, world_seed=5)


def _params(report: Path) -> dict:
    return yaml.safe_load((report / "thresholds.yaml").read_text())["mapval_validator"]["ros__parameters"]


def _rows(report: Path) -> list[dict[str, str]]:
    with (report / "frames.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _same(cell: str, value: float | None) -> bool:
    """A frames.csv cell and a frames.jsonl value (None: NaN) are the same number."""
    return cell == "nan" if value is None else abs(float(cell) - value) < 1e-6


def _node_rule(row: dict[str, str], alarms: dict[str, float]) -> str:
    if row["not_judged"]:  # no map road near the frame: the node judges it not
        return ""
    below = {m: float(row[f"{m}_pred"]) < alarms[f"{m}_error"] for m in METRICS}  # nan is never below
    if below["ios"] and below["iom"]:
        return "fp+fn"
    return "fp" if below["ios"] else "fn" if below["iom"] else "dice" if below["dice"] else "none"


def test_a_second_drive_is_judged_by_the_first_drives_thresholds_not_its_own(
    erroneous_report: Path, second_drive: Generated, tmp_path: Path
) -> None:
    learnt = erroneous_report / "thresholds.yaml"
    applied, derived = tmp_path / "applied", tmp_path / "derived"
    assert main(second_drive.study_args(applied, "--examples", "0", "--thresholds", str(learnt))) == 0
    assert main(second_drive.study_args(derived, "--examples", "0")) == 0
    first, used, own = _params(erroneous_report), _params(applied), _params(derived)
    assert used["alarms"] == first["alarms"] and own["alarms"] != first["alarms"]  # nothing fit on these frames
    assert used["edge_tolerance"] == first["edge_tolerance"] == EDGE_TOLERANCE[RATE] > 0.0
    assert used["coverage_radius_m"] == first["coverage_radius_m"] == COVERAGE_RADIUS_M
    # The ROI the thresholds hold for, the first study's: named from the second's folder by its absolute path.
    assert first["roi"] == {"mask_file": "roi.png"} and not (applied / "roi.png").exists()
    assert Path(used["roi"]["mask_file"]) == (erroneous_report / "roi.png").resolve()
    rows = [r for r in _rows(applied) if r["dropped"] == "no"]
    assert rows and all(r["reported"] == _node_rule(r, first["alarms"]) for r in rows)
    # Judged on the map as given: the frames' metrics are the derived study's on the given map (its frames.jsonl;
    # a study that repairs the map reports the repaired one's), only the thresholds differ.
    lines = (derived / "frames.jsonl").read_text().splitlines()[1:]
    given = {r["frame"]: r.get("dice_pred") for r in map(json.loads, lines)}
    assert all(_same(r["dice_pred"], given[r["frame"]]) for r in rows)
    summary = json.loads((applied / "summary.json").read_text())
    assert summary["false_alarms"]["written"] == "file" and "file" not in summary["false_alarms"]["cross_validation"]
    header = (applied / "thresholds.yaml").read_text().split("mapval_validator:")[0]
    assert f"applied from {learnt}" in header and "file (this file)" in header


def test_an_applied_set_refuses_a_grid_edge_tolerance_or_coverage_radius_it_was_not_measured_on(
    erroneous_report: Path, second_drive: Generated, tmp_path: Path, capsys
) -> None:
    args = second_drive.study_args(tmp_path / "r", "--thresholds", str(erroneous_report / "thresholds.yaml"))
    assert main([*args, "--bev", "5,30,12,0.25"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "differs from the grid of --thresholds" in err[0]
    assert main([*args, "--edge-tolerance", "0.3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--edge-tolerance 0.3 differs from" in err[0]
    assert main([*args, "--edge-tolerance", "-1"]) == 2
    capsys.readouterr()
    assert main([*args, "--coverage-radius", "20"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--coverage-radius 20 differs from 15 m of --thresholds" in err[0]
    assert main([*args, "--coverage-radius", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--coverage-radius must be a number of metres in [1, 50], got 0.5" in err[0]
    bad = tmp_path / "bad.yaml"
    text = (erroneous_report / "thresholds.yaml").read_text()
    for wrong, said in (
        (
            re.sub(r"edge_tolerance: [0-9.]+", "edge_tolerance: -0.5", text),
            "edge_tolerance must be a number of metres in [0, 5]",
        ),
        (
            re.sub(r"coverage_radius_m: [0-9.]+", "coverage_radius_m: 60.0", text),
            "coverage_radius_m must be a number of metres in [1, 50]",
        ),
    ):
        bad.write_text(wrong)
        assert main(second_drive.study_args(tmp_path / "r", "--thresholds", str(bad))) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"--thresholds {bad}: {said}" in err[0]
    assert not (tmp_path / "r").exists()


def test_the_papers_recipe_is_written_when_asked_for(second_drive: Generated, tmp_path: Path) -> None:
    out = tmp_path / "paper"
    assert main(second_drive.study_args(out, "--examples", "0", "--thresholds-from", "paper")) == 0
    summary = json.loads((out / "summary.json").read_text())
    paper = summary["threshold_sets"]["paper"]
    assert _params(out)["alarms"] == {f"{m}_{level}": paper[level][m] for m in METRICS for level in ("warn", "error")}
    assert _params(out)["edge_tolerance"] == 0.0  # the paper's recipe on the paper's metrics
    assert summary["false_alarms"]["written"] == "paper" and paper["error"]["source"] == "lower whisker"
    header = (out / "thresholds.yaml").read_text().split("mapval_validator:")[0]
    assert "the paper's recipe" in header and "paper (this file)" in header and "false-alarm-rate:" in header
