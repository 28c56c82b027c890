"""Thresholds held down by outlying learn frames are named, with what would let them go (issue 21)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mapval_ros.study.analysis import Analysis
from mapval_ros.study.calibration import CONFIDENCE, allowed_alarms, frames_for
from mapval_ros.study.config import StudyConfig
from mapval_ros.study.held_down import LONGEST, frames_for_share, held_down, held_down_summary, held_down_text
from mapval_ros.study.record import FrameRecord
from mapval_ros.study.threshold_report import false_alarm_markdown, false_alarms, write_thresholds
from mapval_ros.study.threshold_sets import rate_sets

RATE = 0.05


def _metrics(n: int, low: dict[int, float], seed: int = 3) -> dict[str, np.ndarray]:
    """Clean ground truth of ``n`` frames in [0.95, 1]; IoS of the frames in ``low`` set to their value."""
    rng = np.random.default_rng(seed)
    metrics = {m: rng.uniform(0.95, 1.0, n) for m in ("ios", "iom", "dice")}
    for i, value in low.items():
        metrics["ios"][i] = value
    return metrics


def _names(n: int) -> np.ndarray:
    return np.array([f"town_{i // 10:06d}_{i:06d}" for i in range(n)], dtype=object)


@pytest.mark.parametrize("alarms", range(12))
def test_the_frames_needed_are_where_the_rule_first_allows_the_alarms(alarms: int) -> None:
    n = frames_for(alarms, RATE)
    assert allowed_alarms(n, RATE) >= alarms > allowed_alarms(n - 1, RATE)


def test_the_frames_needed_by_hand() -> None:
    # P(Binomial(n, 0.05) = 0) = 0.95^n <= 0.1 from n = 45 on; two alarms from 105 on (P(<= 2) = 0.0990 there).
    assert [frames_for(a, RATE) for a in (0, 1, 2)] == [45, 77, 105]


@pytest.mark.parametrize("share", [0.01, 0.025, 2 / 60])
def test_the_frames_needed_at_a_share_are_the_first_drive_length_that_lets_it_alarm(share: float) -> None:
    n = frames_for_share(share, RATE)
    assert n is not None and allowed_alarms(n, RATE) >= math.ceil(share * n)
    assert all(allowed_alarms(k, RATE) < math.ceil(share * k) for k in range(1, n))


def test_a_share_at_the_rate_is_never_let_go_and_one_near_it_not_within_the_longest_drive() -> None:
    assert frames_for_share(RATE, RATE) is None and frames_for_share(0.06, RATE) is None
    assert frames_for_share(0.049, RATE) is None and allowed_alarms(LONGEST, RATE) < 0.049 * LONGEST


def test_two_outlying_frames_are_named_with_the_threshold_without_them_and_the_frames_needed() -> None:
    metrics = _metrics(60, {17: 0.01, 42: 0.0})
    _, warn, fit = rate_sets(metrics, RATE)
    assert fit.allowed == 0 and fit.thresholds["ios"] == 0.0  # 60 frames let none alarm: IoS stays under both
    (held,) = held_down(metrics, _names(60), fit, warn)
    assert held.metric == "ios" and held.threshold == 0.0
    assert held.frames == (("town_000004_000042", 0.0), ("town_000001_000017", 0.01))
    third = np.sort(metrics["ios"])[2]
    assert held.released == np.floor(third * 1000) / 1000 and held.released > 0.9
    assert held.alarms == 2 and held.frames_needed == 105
    assert held.frames_at_share == frames_for_share(2 / 60, RATE)


def test_the_warn_threshold_is_held_down_too_when_twice_the_rate_lets_them_go_no_more() -> None:
    """60 frames let the warn set (10 %) let two go: it alarms; 30 let none: the node WARNs as little as it alarms."""
    for n, warn_held in ((60, False), (30, True)):
        metrics = _metrics(n, {17: 0.01, 22: 0.0})
        _, warn, fit = rate_sets(metrics, RATE)
        (held,) = held_down(metrics, _names(n), fit, warn)
        assert held.warn == warn.ios and held.warn_held == warn_held and (warn.ios > 0.9) != warn_held
        (text,) = held_down_text([held.to_dict()], n, RATE, CONFIDENCE)
        assert (f"The IoS warn threshold {warn.ios:.3f} is held down too" in text) == warn_held
        assert (f"The IoS warn threshold {warn.ios:.3f} is not" in text) != warn_held
        assert ("(warn 0.000 too)" in held_down_summary([held.to_dict()])) == warn_held


def test_without_outliers_nothing_is_held_down() -> None:
    metrics = _metrics(60, {})
    _, warn, fit = rate_sets(metrics, RATE)
    assert held_down(metrics, _names(60), fit, warn) == []


def test_an_outlier_the_rule_lets_go_holds_nothing_down() -> None:
    metrics = _metrics(100, {42: 0.0})  # 100 frames let one alarm: the frame at 0 is let go
    _, warn, fit = rate_sets(metrics, RATE)
    assert fit.thresholds["ios"] > 0.9
    assert held_down(metrics, _names(100), fit, warn) == []


def _records(metrics: dict[str, np.ndarray]) -> list[FrameRecord]:
    return [
        FrameRecord(name, "val", "town", "no", dice_gt=d, ios_gt=s, iom_gt=m, dice_pred=d, ios_pred=s, iom_pred=m)
        for name, d, s, m in zip(_names(60), metrics["dice"], metrics["ios"], metrics["iom"], strict=True)
    ]


def test_the_report_and_thresholds_yaml_warn_of_the_held_down_threshold(tmp_path: Path) -> None:
    analysis = Analysis(_records(_metrics(60, {17: 0.01, 42: 0.0})))
    data = {
        "inputs": {"dataset": "town"},
        "false_alarms": false_alarms(analysis),
        "threshold_sets": {r: {s.name: s.to_dict() for s in pair} for r, pair in analysis.sets.items()},
    }
    json.dumps(data["false_alarms"]["held_down"])  # summary.json holds it as it is
    config = StudyConfig(dataset=tmp_path, predictions=tmp_path, maps=(tmp_path / "map.osm",))
    write_thresholds(analysis, data, config, tmp_path / "thresholds.yaml")
    header = (tmp_path / "thresholds.yaml").read_text()
    report = "\n".join(false_alarm_markdown(data))
    for text in (header, report):
        assert "IoS error threshold 0.000 is held down" in text
        assert "town_000004_000042 (0.000), town_000001_000017 (0.010)" in text
        assert "from 105 judged frames on (60 now)" in text
        assert f"as often (3.3 % of its frames) lets them go from {frames_for_share(2 / 60, RATE)} frames on" in text
        assert "IoM error threshold" not in text and "dice error threshold" not in text
    calm = Analysis(_records(_metrics(60, {})))
    assert false_alarms(calm)["held_down"] == []


def test_a_study_of_a_clean_map_warns_of_nothing(clean_report: Path) -> None:
    assert json.loads((clean_report / "summary.json").read_text())["false_alarms"]["held_down"] == []
    for name in ("report.md", "thresholds.yaml"):
        assert "WARNING" not in (clean_report / name).read_text()
