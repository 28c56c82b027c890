"""Thresholds at a false-alarm rate, on hand-worked numbers: quantiles, the split over metrics, cross-validation,
the node's reporting rule, and reading another study's thresholds.yaml."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mapval_ros.errors import ConfigError
from mapval_ros.study.calibration import calibrate, cross_validate, joint_share, quantile_threshold, sequence_of
from mapval_ros.study.classify import node_types
from mapval_ros.study.threshold_sets import rate_sets, read_thresholds
from mapval_ros.study.thresholds import ThresholdSet, thresholds_yaml
from mapval_ros.validation.bev import BevGrid

#: Twenty values, sorted: 0.80, 0.85, 0.90, then 0.950 … 0.999.
VALUES = np.array([0.80, 0.85, 0.90] + [round(0.95 + 0.003 * i, 3) for i in range(17)])


@pytest.mark.parametrize(
    "share, expected",
    [
        (0.0, 0.8),  # nothing may be below: the smallest value itself (strictly below counts)
        (0.05, 0.85),  # 1 of 20 may be below: the second value
        (0.10, 0.9),  # 2 of 20
        (0.12, 0.9),  # 2.4 → still 2
        (0.15, 0.95),  # 3 of 20
        (0.25, 0.956),  # 5 of 20: the sixth value
    ],
)
def test_the_threshold_lets_at_most_the_share_fall_below(share: float, expected: float) -> None:
    threshold = quantile_threshold(VALUES, share)
    assert threshold == pytest.approx(expected)
    assert np.count_nonzero(VALUES < threshold) <= math.floor(share * len(VALUES) + 1e-9)


def test_the_threshold_is_rounded_down_ignores_nan_and_is_nan_without_values() -> None:
    # 0.9567 rounds to 0.957 but would then let it fall below: down to 0.956.
    assert quantile_threshold(np.array([0.9, 0.9567, 0.99, 0.995, np.nan]), 0.25) == 0.956
    assert math.isnan(quantile_threshold(np.array([np.nan]), 0.1))


def _metrics(ios: list[float], iom: list[float], dice: list[float]) -> dict[str, np.ndarray]:
    return {"ios": np.array(ios), "iom": np.array(iom), "dice": np.array(dice)}


def test_the_rate_is_split_by_the_union_bound_when_each_metric_fails_on_other_frames() -> None:
    # 30 frames; frames 0-2 low in IoS only, 3-5 in IoM only, 6-8 in dice only. At 0.1 (3 frames) no single
    # metric may use the whole rate: the common share falls to 1 frame each (1/30 = rate / 3).
    good = [0.99] * 30
    ios, iom, dice = list(good), list(good), list(good)
    for i in range(3):
        ios[i], iom[3 + i], dice[6 + i] = 0.80 + 0.01 * i, 0.80 + 0.01 * i, 0.80 + 0.01 * i
    fit = calibrate(_metrics(ios, iom, dice), 0.1)
    assert fit.per_metric_share == pytest.approx(0.1 / 3)
    assert fit.thresholds == {"ios": 0.81, "iom": 0.81, "dice": 0.81}
    assert (fit.alarms, fit.frames) == (3, 30)  # the lowest frame of each metric


def test_the_whole_rate_goes_to_each_metric_when_they_fail_together() -> None:
    # The same three frames are low in every metric (a map offset lowers all three): the joint rate is one
    # metric's, so each gets the whole rate.
    values = [0.80, 0.81, 0.82] + [0.99] * 27
    fit = calibrate(_metrics(values, values, values), 0.1)
    assert fit.per_metric_share == pytest.approx(0.1)
    assert fit.thresholds == {"ios": 0.99, "iom": 0.99, "dice": 0.99} and fit.alarms == 3


def test_the_warn_set_sits_at_twice_the_rate_never_below_the_error_set() -> None:
    rng = np.random.default_rng(3)
    metrics = {m: 1.0 - rng.beta(1, 30, 200) for m in ("ios", "iom", "dice")}
    error, warn, fit = rate_sets(metrics, 0.05)
    assert joint_share(metrics, {m: getattr(error, m) for m in metrics})[0] <= 10
    assert joint_share(metrics, {m: getattr(warn, m) for m in metrics})[0] <= 20
    assert all(getattr(warn, m) >= getattr(error, m) for m in metrics) and error.recipe == "false-alarm-rate"
    assert 0.05 / 3 <= fit.per_metric_share <= 0.05


def test_cross_validation_holds_out_whole_sequences() -> None:
    # Four sequences of two frames; sequence c is low everywhere. Fit = each metric's minimum over the training
    # frames. Folds (sorted, in turn): a, b, c, d. Holding out c, the fit on a, b, d sits at 0.9: both c frames
    # alarm; holding out any other, c's 0.5 is in the fit and nothing alarms.
    names = ["a_1_1", "a_1_2", "b_1_1", "b_1_2", "c_1_1", "c_1_2", "d_1_1", "d_1_2"]
    sequences = np.array([sequence_of(n) for n in names], dtype=object)
    assert sequences[0] == "a_1"
    values = np.array([0.9, 0.95, 0.92, 0.97, 0.5, 0.6, 0.93, 0.99])
    metrics = _metrics(values, values, values)
    seen: list[list[str]] = []

    def fit(train: np.ndarray) -> dict[str, float]:
        seen.append(sorted(set(sequences[train])))
        return {m: float(v[train].min()) for m, v in metrics.items()}

    cv = cross_validate(sequences, metrics, fit, folds=5)
    assert (cv.folds, cv.sequences, cv.alarms, cv.frames) == (4, 4, 2, 8) and cv.rate == 0.25
    assert seen == [["b_1", "c_1", "d_1"], ["a_1", "c_1", "d_1"], ["a_1", "b_1", "d_1"], ["a_1", "b_1", "c_1"]]
    one = cross_validate(np.array(["a_1", "a_1"], dtype=object), _metrics([1, 1], [1, 1], [1, 1]), fit)
    assert one.folds == 1 and math.isnan(one.rate)


SET = ThresholdSet("error", "test", 0.9, 0.9, 0.9)


@pytest.mark.parametrize(
    "ios, iom, dice, expected",
    [
        (0.95, 0.95, 0.95, "none"),
        (0.85, 0.95, 0.95, "fp"),  # IoS below: the node's IoS alarm
        (0.95, 0.85, 0.95, "fn"),
        (0.85, 0.85, 0.80, "fp+fn"),
        (0.95, 0.95, 0.85, "dice"),  # dice alone below: it says so
        (0.85, 0.95, 0.85, "fp"),  # dice below too: the typed metric names it
        (0.90, 0.90, 0.90, "none"),  # at a threshold is not below it
        (math.nan, math.nan, math.nan, "none"),  # undefined: no evidence
        (math.nan, 0.5, 0.5, "fn"),
    ],
)
def test_the_node_rule_reports_what_is_below(ios: float, iom: float, dice: float, expected: str) -> None:
    assert node_types(np.array([dice]), np.array([ios]), np.array([iom]), SET)[0] == expected


def test_a_thresholds_file_reads_back_and_a_wrong_one_is_refused(tmp_path: Path) -> None:
    error = ThresholdSet("error", "x", 0.91, 0.92, 0.93)
    warn = ThresholdSet("warn", "x", 0.95, 0.96, 0.97)
    path = tmp_path / "thresholds.yaml"
    path.write_text(thresholds_yaml(error, warn, BevGrid(), "ground", None, "a header"))
    (e, w), params = read_thresholds(path)
    assert (e.dice, e.ios, e.iom, w.dice, w.ios, w.iom) == (0.91, 0.92, 0.93, 0.95, 0.96, 0.97)
    assert e.recipe == "file" and params["occluders"] == "ground"
    for text in ("not: [a, thresholds file", "mapval_validator: {ros__parameters: {alarms: {ios_warn: 0.9}}}"):
        path.write_text(text)
        with pytest.raises(ConfigError, match="not a thresholds.yaml"):
            read_thresholds(path)
    swapped = ThresholdSet("error", "x", 0.95, 0.96, 0.97), ThresholdSet("warn", "x", 0.91, 0.92, 0.93)
    path.write_text(thresholds_yaml(*swapped, BevGrid(), "ground", None, "swapped"))
    with pytest.raises(ConfigError, match="above its warn"):
        read_thresholds(path)
