"""Thresholds at a false-alarm rate, on hand-worked numbers: the binomial bound on new frames, order statistics,
the split over metrics, cross-validation, the node's reporting rule, and reading another study's thresholds.yaml."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mapval_ros.errors import ConfigError
from mapval_ros.study.calibration import (
    allowed_alarms,
    binomial_cdf,
    calibrate,
    confidence_of,
    cross_validate,
    folds_of,
    joint_share,
    order_threshold,
    sequence_of,
    upper_rate,
)
from mapval_ros.study.classify import node_types
from mapval_ros.study.threshold_sets import rate_sets, read_thresholds
from mapval_ros.study.thresholds import Calibrated, ThresholdSet, thresholds_yaml
from mapval_ros.validation.bev import BevGrid

#: Twenty values, sorted: 0.80, 0.85, 0.90, then 0.950 … 0.998.
VALUES = np.array([0.80, 0.85, 0.90] + [round(0.95 + 0.003 * i, 3) for i in range(17)])


def test_the_binomial_tail_by_hand() -> None:
    assert binomial_cdf(0, 40, 0.05) == pytest.approx(0.95**40)  # 0.1285
    assert binomial_cdf(1, 80, 0.05) == pytest.approx(0.95**80 + 80 * 0.05 * 0.95**79)  # 0.0860
    assert binomial_cdf(-1, 10, 0.5) == 0.0 and binomial_cdf(10, 10, 0.5) == 1.0
    # The paper's 3475 frames: no overflow, and the mean's tail is about a half.
    assert 0.45 < binomial_cdf(173, 3475, 0.05) < 0.55


@pytest.mark.parametrize(
    "n, allowed",
    [
        (20, -1),  # 0.95^20 = 0.358: even no alarm leaves a 36 % chance that new frames see more than 5 %
        (40, -1),  # 0.95^40 = 0.129 > 0.1
        (45, 0),  # 0.95^45 = 0.0994 <= 0.1; one alarm: 0.0994 + 45 · 0.05 · 0.95^44 = 0.335
        (80, 1),  # P(<= 1) = 0.0860; P(<= 2) = 0.0860 + 3160 · 0.05² · 0.95^78 = 0.231
    ],
)
def test_the_alarms_allowed_keep_new_frames_within_the_rate_with_90_percent(n: int, allowed: int) -> None:
    assert allowed_alarms(n, 0.05, 0.9) == allowed
    if allowed >= 0:
        assert confidence_of(allowed, n, 0.05) >= 0.9 > confidence_of(allowed + 1, n, 0.05)


def test_the_upper_bound_of_the_rate_by_hand() -> None:
    # No alarm in n: P(Binomial(n, u) = 0) = (1 - u)^n = 0.1, so u = 1 - 0.1^(1/n): 4.99 % for 45 frames.
    assert upper_rate(0, 45, 0.9) == pytest.approx(1.0 - 0.1 ** (1 / 45), abs=1e-9)
    assert upper_rate(0, 45, 0.9) <= 0.05 < upper_rate(0, 44, 0.9)
    assert upper_rate(3, 3, 0.9) == 1.0 and math.isnan(upper_rate(0, 0, 0.9))
    assert binomial_cdf(2, 80, upper_rate(2, 80, 0.9)) == pytest.approx(0.1, abs=1e-9)


@pytest.mark.parametrize(
    "below, expected",
    [
        (0, 0.8),  # nothing may be below: the smallest value itself (strictly below counts)
        (1, 0.85),  # the second value
        (2, 0.9),
        (3, 0.95),
        (5, 0.956),  # the sixth value
        (20, 1.0),  # every value may be below
    ],
)
def test_the_threshold_lets_at_most_so_many_fall_below(below: int, expected: float) -> None:
    threshold = order_threshold(VALUES, below)
    assert threshold == pytest.approx(expected)
    assert np.count_nonzero(VALUES < threshold) <= below


def test_the_threshold_is_rounded_down_ignores_nan_and_is_nan_without_values() -> None:
    # 0.9567 rounds to 0.957 but would then let it fall below: down to 0.956.
    assert order_threshold(np.array([0.9, 0.9567, 0.99, 0.995, np.nan]), 1) == 0.956
    assert math.isnan(order_threshold(np.array([np.nan]), 0))


def _metrics(ios: list[float], iom: list[float], dice: list[float]) -> dict[str, np.ndarray]:
    return {"ios": np.array(ios), "iom": np.array(iom), "dice": np.array(dice)}


def test_metrics_failing_together_share_the_allowed_alarm() -> None:
    # 80 frames: one alarm allowed. Frames 0 and 1 are low in every metric (a map offset lowers all three): each
    # metric lets its lowest below, the same frame, and the thresholds sit at the second frame's 0.81.
    values = [0.80, 0.81, 0.82] + [0.99] * 77
    fit = calibrate(_metrics(values, values, values), 0.05)
    assert (fit.allowed, fit.alarms, fit.frames) == (1, 1, 80)
    assert fit.per_metric == {"ios": 1, "iom": 1, "dice": 1}
    assert fit.thresholds == {"ios": 0.81, "iom": 0.81, "dice": 0.81}
    assert fit.confidence == pytest.approx(1 - binomial_cdf(1, 80, 0.05)) and fit.confidence >= 0.9


def test_the_allowed_alarm_goes_where_it_raises_a_threshold_most() -> None:
    # 80 frames, one alarm allowed; frame 0 low in IoS only (0.80), 1 in IoM only (0.81), 2 in dice only (0.82).
    # Letting each metric's lowest below would alarm on 3 frames. One step each is possible alone: IoS 0.80 → 0.99
    # (+0.19), IoM 0.81 → 0.99 (+0.18), dice 0.82 → 0.99 (+0.17): IoS takes it; the others stay at their minimum.
    good = [0.99] * 80
    ios, iom, dice = list(good), list(good), list(good)
    ios[0], iom[1], dice[2] = 0.80, 0.81, 0.82
    fit = calibrate(_metrics(ios, iom, dice), 0.05)
    assert (fit.allowed, fit.alarms) == (1, 1) and fit.per_metric == {"ios": 1, "iom": 0, "dice": 0}
    assert fit.thresholds == {"ios": 0.99, "iom": 0.81, "dice": 0.82}


def test_too_few_frames_let_none_below_and_say_the_confidence_reached() -> None:
    values = list(VALUES)  # 20 frames: no order statistic holds 5 % with 90 %
    fit = calibrate(_metrics(values, values, values), 0.05)
    assert (fit.allowed, fit.alarms) == (-1, 0) and fit.per_metric == {"ios": 0, "iom": 0, "dice": 0}
    assert fit.thresholds["dice"] == 0.8
    assert fit.confidence == pytest.approx(1 - 0.95**20)  # 64 %
    assert fit.upper_rate == pytest.approx(1 - 0.1 ** (1 / 20))  # 10.9 %


def test_new_frames_see_at_most_the_rate_in_nine_of_ten_fits() -> None:
    # 600 fits on 80 frames of one metric uniform on [0, 1] (so a threshold t alarms on a share t of new frames):
    # the bound says P(share > 5 %) = P(Binomial(80, 0.05) <= 1) = 8.6 %. A threshold at the 5 % quantile of the
    # frames (4 of 80 below) would exceed it in P(Binomial(80, 0.05) <= 4) = 63 % of fits.
    rng = np.random.default_rng(7)
    shares = []
    for _ in range(600):
        v = rng.random(80)
        shares.append(calibrate(_metrics(v, v, v), 0.05).thresholds["ios"])
    assert np.mean(np.array(shares) > 0.05) == pytest.approx(binomial_cdf(1, 80, 0.05), abs=0.035)  # 3 σ


def test_the_warn_set_sits_at_twice_the_rate_never_below_the_error_set() -> None:
    rng = np.random.default_rng(3)
    metrics = {m: 1.0 - rng.beta(1, 30, 200) for m in ("ios", "iom", "dice")}
    error, warn, fit = rate_sets(metrics, 0.05)
    assert fit.allowed == allowed_alarms(200, 0.05) == 5
    assert joint_share(metrics, {m: getattr(error, m) for m in metrics})[0] <= 5
    assert joint_share(metrics, {m: getattr(warn, m) for m in metrics})[0] <= allowed_alarms(200, 0.1) == 14
    assert all(getattr(warn, m) >= getattr(error, m) for m in metrics) and error.recipe == "false-alarm-rate"


def test_folds_take_whole_sequences_in_turn() -> None:
    sequences = np.array(["b_1", "a_1", "c_1", "a_1", "b_1"], dtype=object)
    fold, k = folds_of(sequences, 2)
    assert k == 2 and list(fold) == [1, 0, 0, 0, 1]  # a → 0, b → 1, c → 0
    assert folds_of(np.array(["a_1"], dtype=object), 5)[1] == 1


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
    path.write_text(thresholds_yaml(error, warn, Calibrated(BevGrid(), "ground", 0.5, 20.0, None), "a header"))
    (e, w), params = read_thresholds(path)
    assert (e.dice, e.ios, e.iom, w.dice, w.ios, w.iom) == (0.91, 0.92, 0.93, 0.95, 0.96, 0.97)
    assert e.recipe == "file" and params["occluders"] == "ground" and params["edge_tolerance"] == 0.5
    assert params["coverage_radius_m"] == 20.0
    for text in ("not: [a, thresholds file", "mapval_validator: {ros__parameters: {alarms: {ios_warn: 0.9}}}"):
        path.write_text(text)
        with pytest.raises(ConfigError, match="not a thresholds.yaml"):
            read_thresholds(path)
    swapped = ThresholdSet("error", "x", 0.95, 0.96, 0.97), ThresholdSet("warn", "x", 0.91, 0.92, 0.93)
    path.write_text(thresholds_yaml(*swapped, Calibrated(BevGrid(), "ground", 0.0, 15.0, None), "swapped"))
    with pytest.raises(ConfigError, match="above its warn"):
        read_thresholds(path)
