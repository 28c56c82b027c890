"""Thresholds at a false-alarm rate the user chooses, held on frames they were not fit on.

The clean ground truth at the corrected pose is a perfect segmentation: every
frame in which one of its metrics falls below the node's threshold is an alarm
the map caused. A threshold fit so that a share ``rate`` of these frames falls
below it would alarm on about ``rate`` of *new* frames only on average, and
above it half the time. So the threshold is a conservative order statistic: if
``a`` of ``n`` frames fall strictly below a threshold ``t``, then ``t`` is at most
the (a+1)-th smallest value, and the share of new frames (exchangeable with
these) below the (a+1)-th smallest exceeds ``rate`` only when fewer than a+1 of
the ``n`` fall below the true ``rate`` quantile: with probability
P(Binomial(n, rate) <= a). :func:`allowed_alarms` is the largest ``a`` that
keeps this at most 1 - :data:`CONFIDENCE`; with fewer frames than that needs
(45 at 0.05), no frame may alarm and the confidence reached is said instead.
Thresholds are rounded *down* to the 3 decimals of the node's parameters, which
only lowers ``a``.

The node alarms when *any* of IoS, IoM and dice is below its threshold, so the
``a`` frames are shared by the three (:func:`calibrate`): each metric lets the
same number ``j`` of its lowest frames fall below, the largest ``j`` whose
frames together stay within ``a`` (the metrics of one frame move together: a
map offset lowers all three). The bound is exact for one metric; for the three,
``j`` is fit on the frames, and :func:`cross_validate` checks what it gives:
fit on all sequences but one fold, the alarms counted on the held-out fold's
ground truth, pooled over the folds.

Frames are counted one by one, though map error is per street and a street's
frames are not independent: counting a frame below as its whole street, or the
streets as the units, lets no more go (it types fewer errors on a second drive),
and the false WARN a node at the true pose raised at a lower confidence came from
the pose, not the street (docs/study.md, "Counting per street instead of per
frame").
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
#: The confidence that the false-alarm rate on new frames is within the chosen rate.
CONFIDENCE = 0.9
#: The warn thresholds are set at this many times the error set's rate (a WARN asks to look; an ERROR alarms).
WARN_FACTOR = 2.0
#: Folds of the cross-validation (fewer when there are fewer sequences).
FOLDS = 5

Metrics = dict[str, np.ndarray]
Thresholds = dict[str, float]


def _below(values: np.ndarray, threshold: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.asarray(values, dtype=float) < threshold  # NaN is never below: no evidence, as in the node


def binomial_cdf(k: int, n: int, p: float) -> float:
    """P(Binomial(n, p) <= k), summed in log space (no overflow for the paper's 3475 frames)."""
    if k < 0:
        return 0.0
    if k >= n or p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0
    log_p, log_q, log_n = math.log(p), math.log1p(-p), math.lgamma(n + 1)
    terms = (log_n - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * log_p + (n - i) * log_q for i in range(k + 1))
    return min(1.0, math.fsum(math.exp(t) for t in terms))


def allowed_alarms(n: int, rate: float, confidence: float = CONFIDENCE) -> int:
    """The most of ``n`` frames a threshold may alarm on so that the rate on new frames is within ``rate`` with
    ``confidence``: the largest ``a`` with P(Binomial(n, rate) <= a) <= 1 - confidence; -1 when not even 0 does."""
    a = -1
    while a + 1 < n and binomial_cdf(a + 1, n, rate) <= 1.0 - confidence:
        a += 1
    return a


def frames_for(alarms: int, rate: float, confidence: float = CONFIDENCE) -> int:
    """The fewest frames of which :func:`allowed_alarms` lets ``alarms`` alarm: the smallest ``n`` > ``alarms``
    with P(Binomial(n, rate) <= alarms) <= 1 - confidence (45 for none at 0.05 and 0.9)."""
    low, high = max(alarms, 0), max(alarms, 0) + 1  # P is decreasing in n: doubled, then bisected
    while binomial_cdf(alarms, high, rate) > 1.0 - confidence:
        low, high = high, 2 * high
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (mid, high) if binomial_cdf(alarms, mid, rate) > 1.0 - confidence else (low, mid)
    return high


def confidence_of(alarms: int, n: int, rate: float) -> float:
    """The confidence that a threshold with ``alarms`` of ``n`` frames below it alarms on at most ``rate`` of new
    frames: 1 - P(Binomial(n, rate) <= alarms)."""
    return 1.0 - binomial_cdf(alarms, n, rate) if n else math.nan


def upper_rate(alarms: int, n: int, confidence: float) -> float:
    """The one-sided Clopper-Pearson upper bound of a rate from ``alarms`` in ``n``: the ``u`` with
    P(Binomial(n, u) <= alarms) = 1 - confidence (bisection)."""
    if n == 0:
        return math.nan
    if alarms >= n:
        return 1.0
    low, high = alarms / n, 1.0
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if binomial_cdf(alarms, n, mid) > 1.0 - confidence else (low, mid)
    return high


def order_threshold(values: np.ndarray, below: int) -> float:
    """The largest threshold (3 decimals) with at most ``below`` of the finite ``values`` strictly below it.

    NaN when there is no finite value. ``below`` 0 gives the smallest value rounded down: nothing is below it.
    """
    v = np.sort(np.asarray(values, dtype=float)[np.isfinite(values)])
    if len(v) == 0:
        return math.nan
    candidate = 1.0 if below >= len(v) else float(v[below])
    scale = 10**DIGITS
    threshold = math.floor(candidate * scale + 1e-6) / scale
    while threshold > 0.0 and np.count_nonzero(v < threshold) > below:  # 0.95 held as 0.9499999...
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
    """Thresholds at a target rate: the frames each metric lets below at most (``per_metric``), the frames they may
    alarm on together (``allowed``, -1 when too few frames) and do (``alarms`` of ``frames``)."""

    rate: float
    per_metric: dict[str, int]
    allowed: int
    thresholds: Thresholds
    alarms: int
    frames: int

    @property
    def fitted_rate(self) -> float:
        return self.alarms / self.frames if self.frames else math.nan

    @property
    def confidence(self) -> float:
        """The confidence reached that new frames see at most ``rate`` (at least :data:`CONFIDENCE` if allowed >= 0)."""
        return confidence_of(self.alarms, self.frames, self.rate)

    @property
    def upper_rate(self) -> float:
        """The rate new frames see at most, with :data:`CONFIDENCE` (Clopper-Pearson from the fitted alarms)."""
        return upper_rate(self.alarms, self.frames, CONFIDENCE)


def _raised(values: np.ndarray, threshold: float) -> float:
    """The next threshold above ``threshold``: the lowest values not below it let below (ties together); NaN when
    every value is below already."""
    k = int(np.count_nonzero(_below(values, threshold)))
    while k < np.count_nonzero(np.isfinite(values)):
        k += 1
        higher = order_threshold(values, k)
        if higher > threshold:
            return higher
    return math.nan


def calibrate(metrics: Metrics, rate: float, confidence: float = CONFIDENCE) -> Calibration:
    """Per-metric thresholds whose frames below together number at most :func:`allowed_alarms`, spent where they
    raise a threshold most: from every metric at its minimum (nothing below), each step lets the next value of one
    metric below, the step that raises its threshold most among those that stay within the allowed frames (one
    frame far below the rest, e.g. looking down a road the map lacks, is the first let go)."""
    n = len(next(iter(metrics.values())))
    if n == 0:
        return Calibration(rate, dict.fromkeys(ALARM_METRICS, 0), -1, dict.fromkeys(ALARM_METRICS, math.nan), 0, 0)
    allowed = allowed_alarms(n, rate, confidence)
    thresholds = {m: order_threshold(metrics[m], 0) for m in ALARM_METRICS}
    while True:
        steps = []
        for m in ALARM_METRICS:
            higher = _raised(metrics[m], thresholds[m])
            if math.isfinite(higher) and joint_share(metrics, {**thresholds, m: higher})[0] <= max(allowed, 0):
                steps.append((higher - thresholds[m], m, higher))
        if not steps:
            break
        _, m, thresholds[m] = max(steps)
    below = {m: int(np.count_nonzero(_below(metrics[m], thresholds[m]))) for m in ALARM_METRICS}
    alarms, frames = joint_share(metrics, thresholds)
    return Calibration(rate, below, allowed, thresholds, alarms, frames)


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


def folds_of(sequences: np.ndarray, folds: int = FOLDS) -> tuple[np.ndarray, int]:
    """Each frame's fold and the number of folds (at most one per sequence): whole sequences go to one fold
    (neighbouring frames see the same map error: splitting a sequence would test on what was fit), assigned in
    turn in sorted order, so the result is the same on every run."""
    names = np.unique(sequences)
    k = min(folds, len(names))
    fold_of = {name: i % max(k, 1) for i, name in enumerate(names)}
    return np.array([fold_of[s] for s in sequences], dtype=int), k


def cross_validate(
    sequences: np.ndarray, metrics: Metrics, fit: Callable[[np.ndarray], Thresholds], folds: int = FOLDS
) -> CrossValidation:
    """``fit`` (a mask of the frames to fit on → thresholds) on all folds but one (:func:`folds_of`), alarms
    counted on that one."""
    fold, k = folds_of(sequences, folds)
    names = len(np.unique(sequences))
    if k < 2:
        return CrossValidation(k, names, 0, 0)
    alarms = frames = 0
    for held in range(k):
        test = fold == held
        thresholds = fit(~test)
        a, n = joint_share({m: v[test] for m, v in metrics.items()}, thresholds)
        alarms, frames = alarms + a, frames + n
    return CrossValidation(k, names, alarms, frames)
