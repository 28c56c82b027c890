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
    held = sorted((r for r in held if r["dropped"] == "no"), key=lambda r: r["frame"])
    fit = calibrate({m: np.array([r[f"{m}_gt"] for r in held], dtype=float) for m in ALARM_METRICS}, 0.05)
    text = (clean_report / "thresholds.yaml").read_text()
    alarms = yaml.safe_load(text)["mapval_validator"]["ros__parameters"]["alarms"]
    assert {m: alarms[f"{m}_error"] for m in ALARM_METRICS} == fit.thresholds
    header = text.split("mapval_validator:")[0]
    assert "each on a map repaired from the other folds' frames" in header
    # 24 studied frames: P(Binomial(24, 0.05) = 0) = 0.292 <= 0.5 < P(<= 1) = 0.661, so none may alarm; no alarm
    # in 24 bounds the rate at 1 - 0.1^(1/24) = 9.1 % with 90 %.
    assert f"{len(held)} studied frames" in header and "at most 0 may alarm for 5.0 % of new frames" in header
    assert "with 50.0 % confidence" in header and "new frames see at most 9.1 % (90.0 % upper bound)" in header
    summary = json.loads((clean_report / "summary.json").read_text())["false_alarms"]
    assert summary["frames"] == len(held) and summary["allowed_alarms"] == 0 and summary["alarms"] == 0
    report = (clean_report / "report.md").read_text()
    assert "each on a map repaired from the other folds' frames" in report
