"""A study that repairs the map fits its false-alarm-rate thresholds on each frame studied on a map repaired from
the other folds' frames (:mod:`mapval_ros.study.held_out`), and its thresholds.yaml says so."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from mapval_ros.study.calibration import ALARM_METRICS, calibrate, folds_of, sequence_of
from mapval_ros.study.held_out import HELD_OUT_DIR
from mapval_ros.study.repair import CHANGES_CSV, FIGURE, REPAIRED_MAP


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()[1:]]


def test_each_fold_is_studied_on_a_map_repaired_without_it(clean_report: Path) -> None:
    given = {r["frame"]: r for r in _records(clean_report / "frames.jsonl") if r["dropped"] == "no"}
    names = sorted(given)
    fold, k = folds_of(np.array([sequence_of(n) for n in names], dtype=object))
    folders = sorted((clean_report / HELD_OUT_DIR).iterdir())
    assert k == 5 and [f.name for f in folders] == [f"fold_{i}" for i in range(5)]
    for i, folder in enumerate(folders):
        assert (folder / REPAIRED_MAP).is_file() and not (folder / CHANGES_CSV).exists()
        assert not (folder / FIGURE).exists()  # only the map: the lists and figure are the whole repair's
        held = {r["frame"] for r in _records(folder / "frames.jsonl")}
        assert held == {n for n, f in zip(names, fold, strict=True) if f == i}


def test_the_written_thresholds_are_fit_on_the_held_out_frames(clean_report: Path) -> None:
    held = [r for f in (clean_report / HELD_OUT_DIR).iterdir() for r in _records(f / "frames.jsonl")]
    held = sorted((r for r in held if r["dropped"] == "no"), key=lambda r: r["frame"])
    fit = calibrate({m: np.array([r[f"{m}_gt"] for r in held], dtype=float) for m in ALARM_METRICS}, 0.05)
    text = (clean_report / "thresholds.yaml").read_text()
    alarms = yaml.safe_load(text)["mapval_validator"]["ros__parameters"]["alarms"]
    assert {m: alarms[f"{m}_error"] for m in ALARM_METRICS} == fit.thresholds
    header = text.split("mapval_validator:")[0]
    assert "each on a map repaired from the other folds' frames" in header
    assert f"{len(held)} studied frames" in header and "too few for 5.0 % of new frames" in header  # 26 < 45
    summary = json.loads((clean_report / "summary.json").read_text())["false_alarms"]
    assert summary["fit_held_out"] and summary["frames"] == len(held) and summary["allowed_alarms"] == -1
