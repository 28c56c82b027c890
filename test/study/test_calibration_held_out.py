"""A study that repairs the map fits its false-alarm-rate thresholds on the frames judged on maps repaired without
them (``repaired/<fold>/``), and its thresholds.yaml says what they promise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from mapval_ros.study.calibration import ALARM_METRICS, calibrate
from mapval_ros.study.repair import REPAIRED_DIR


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()[1:]]


def test_the_written_thresholds_are_fit_on_the_held_out_frames(clean_report: Path) -> None:
    held = [r for f in sorted((clean_report / REPAIRED_DIR).glob("*/frames.jsonl")) for r in _records(f)]
    held = sorted((r for r in held if r["dropped"] == "no" and not r["not_judged"]), key=lambda r: r["frame"])
    fit = calibrate({m: np.array([r[f"{m}_gt"] for r in held], dtype=float) for m in ALARM_METRICS}, 0.05)
    text = (clean_report / "thresholds.yaml").read_text()
    alarms = yaml.safe_load(text)["mapval_validator"]["ros__parameters"]["alarms"]
    assert {m: alarms[f"{m}_error"] for m in ALARM_METRICS} == fit.thresholds
    header = text.split("mapval_validator:")[0]
    assert "each on a map repaired from the other folds' frames" in header
    # 24 judged frames: fewer than the 45 that let any alarm keep 5 % with 90 % confidence.
    assert f"{len(held)} judged frames" in header and "too few for 5.0 % of new frames" in header
    assert "(45 needed): none alarms, which holds 5.0 % with" in header
    summary = json.loads((clean_report / "summary.json").read_text())["false_alarms"]
    assert summary["frames"] == len(held) and summary["allowed_alarms"] == -1 and summary["alarms"] == 0
    report = (clean_report / "report.md").read_text()
    assert "each on a map repaired from the other folds' frames" in report
