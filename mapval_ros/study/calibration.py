"""Thresholds at a false-alarm rate the user chooses, and the rate they really give on frames they were not fit on.

The clean ground truth at the corrected pose is a perfect segmentation: every
frame in which one of its metrics falls below the node's threshold is an alarm
the map caused. Per metric, the threshold under which at most a share ``q`` of
the ground truth falls is a quantile (:func:`quantile_threshold`), rounded *down*
to the 3 decimals of the node's parameters so the rounding never adds an alarm.

The node alarms when *any* of IoS, IoM and dice is below its threshold, so the
rate is split over the three metrics (:func:`calibrate`): the union bound
(``rate / 3`` each) always holds; the metrics of one frame move together (a map
offset lowers all three), so the largest common ``q`` whose joint rate on the
frames stays within ``rate`` is taken instead, never below ``rate / 3``.

A rate measured on the frames the thresholds were fit on is optimistic.
:func:`cross_validate` fits on all sequences but one fold and counts the alarms
on the held-out fold's ground truth: pooled over the folds, the rate a new
drive over the same roads can expect.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .thresholds import DIGITS

#: The metrics the node alarms on, each below its own threshold.
ALARM_METRICS = ("ios", "iom", "dice")
DEFAULT_RATE = 0.05
#: The warn thresholds are set at this many times the error set's rate (a WARN asks to look; an ERROR alarms).
WARN_FACTOR = 2.0
#: Folds of the cross-validation (fewer when there are fewer sequences).
FOLDS = 5

Metrics = dict[str, np.ndarray]
Thresholds = dict[str, float]


def _below(values: np.ndarray, threshold: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.asarray(values, dtype=float) < threshold  # NaN is never below: no evidence, as in the node


def quantile_threshold(values: np.ndarray, share: float) -> float:
    """The largest threshold (3 decimals) with at most ``share`` of the finite ``values`` strictly below it.

    NaN when there is no finite value. ``share`` 0 gives the smallest value rounded down: nothing is below it.
    """
    v = np.sort(np.asarray(values, dtype=float)[np.isfinite(values)])
    if len(v) == 0:
        return math.nan
    allowed = math.floor(share * len(v) + 1e-9)
    candidate = 1.0 if allowed >= len(v) else float(v[allowed])
    scale = 10**DIGITS
    threshold = math.floor(candidate * scale + 1e-6) / scale
    while threshold > 0.0 and np.count_nonzero(v < threshold) > allowed:  # 0.95 held as 0.9499999...
        threshold = round(threshold - 1.0 / scale, DIGITS)
    return threshold


def joint_share(metrics: Metrics, thresholds: Thresholds) -> tuple[int, int]:
    """Frames with any metric below its threshold, and the frames: what the node would alarm on per frame."""
    n = len(next(iter(metrics.values())))
    alarms = np.zeros(n, dtype=bool)
    for m in ALARM_METRICS:
        alarms |= _below(metrics[m], thresholds[m])
    return int(alarms.sum()), n


@dataclass(frozen=True)
class Calibration:
    """Thresholds at a target rate: the per-metric share ``q`` they sit at, and the rate they give on the frames."""

    rate: float
    per_metric_share: float
    thresholds: Thresholds
    alarms: int
    frames: int

    @property
    def fitted_rate(self) -> float:
        return self.alarms / self.frames if self.frames else math.nan


def calibrate(metrics: Metrics, rate: float) -> Calibration:
    """Per-metric thresholds at the largest common share whose joint alarm rate on ``metrics`` is within ``rate``.

    Shares are tried from ``rate`` down in steps of one frame; at ``rate / 3`` the union bound holds, so the
    search ends there or above (up to ties and rounding, which only lower the count).
    """
    n = len(next(iter(metrics.values())))
    if n == 0:
        return Calibration(rate, math.nan, dict.fromkeys(ALARM_METRICS, math.nan), 0, 0)
    floor_share = rate / len(ALARM_METRICS)
    steps = math.floor(rate * n + 1e-9)
    shares = [j / n for j in range(steps, -1, -1) if j / n > floor_share] + [floor_share]
    for share in shares:
        thresholds = {m: quantile_threshold(metrics[m], share) for m in ALARM_METRICS}
        alarms, frames = joint_share(metrics, thresholds)
        if alarms <= rate * frames + 1e-9:
            break
    return Calibration(rate, share, thresholds, alarms, frames)


def sequence_of(frame: str) -> str:
    """A Cityscapes frame's sequence: ``<city>_<seq>`` of ``<city>_<seq>_<frame>``."""
    return "_".join(frame.split("_")[:2])


@dataclass(frozen=True)
class CrossValidation:
    """Alarms on held-out ground truth, pooled over the folds; NaN rate with fewer than two sequences."""

    folds: int
    sequences: int
    alarms: int
    frames: int

    @property
    def rate(self) -> float:
        return self.alarms / self.frames if self.frames else math.nan

    def to_dict(self) -> dict[str, float | int]:
        return {**self.__dict__, "rate": self.rate}


def cross_validate(
    sequences: np.ndarray, metrics: Metrics, fit: Callable[[np.ndarray], Thresholds], folds: int = FOLDS
) -> CrossValidation:
    """``fit`` (a mask of the frames to fit on → thresholds) on all folds but one, alarms counted on that one.

    Whole sequences go to one fold (neighbouring frames see the same map error: splitting a sequence would
    test on what was fit), assigned in turn in sorted order, so the result is the same on every run.
    """
    names = np.unique(sequences)
    k = min(folds, len(names))
    if k < 2:
        return CrossValidation(k, len(names), 0, 0)
    fold_of = {name: i % k for i, name in enumerate(names)}
    fold = np.array([fold_of[s] for s in sequences])
    alarms = frames = 0
    for held in range(k):
        test = fold == held
        thresholds = fit(~test)
        a, n = joint_share({m: v[test] for m, v in metrics.items()}, thresholds)
        alarms, frames = alarms + a, frames + n
    return CrossValidation(k, len(names), alarms, frames)
