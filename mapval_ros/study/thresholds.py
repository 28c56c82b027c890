"""Which frames set the thresholds, their box statistics, and the two named threshold sets (paper Fig. 9).

The ground truth at the corrected pose shows how well a correct segmentation can
fit this map: its spread is the map's own error. The frames whose ground truth
fits above the median (or above ``--min-dice``) are kept, as the paper keeps
dice > 0.91; over them, each metric's box (quartiles, whiskers at 1.5 IQR as
box plots draw them) gives two threshold sets: the *lower whisker* (error) and
the *lower quartile* (warn). Thresholds are rounded to the 3 decimals the node's
parameters are written with, and the study classifies with the rounded values,
so ``thresholds.yaml`` does online what the study counted offline.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import yaml

from ..validation.bev import BevGrid

METRICS = ("dice", "ios", "iom")
WHISKER_IQR = 1.5
DIGITS = 3
NODE = "mapval_validator"


@dataclass(frozen=True)
class BoxStats:
    """A box plot's numbers for one metric: quartiles, whiskers (the data points furthest out within 1.5 IQR)."""

    n: int
    q1: float
    median: float
    q3: float
    lower_whisker: float
    upper_whisker: float
    mean: float
    std: float

    @classmethod
    def of(cls, values: np.ndarray) -> BoxStats:
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if len(v) == 0:
            return cls(0, *([math.nan] * 7))
        q1, median, q3 = (float(x) for x in np.percentile(v, [25, 50, 75]))
        iqr = q3 - q1
        lower = float(v[v >= q1 - WHISKER_IQR * iqr].min())
        upper = float(v[v <= q3 + WHISKER_IQR * iqr].max())
        return cls(len(v), q1, median, q3, lower, upper, float(v.mean()), float(v.std()))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ThresholdSet:
    """One threshold per metric: a frame below one is bad for it. ``name`` is ``error`` or ``warn``; ``recipe``
    what made it (``paper``, ``false-alarm-rate``, ``file``)."""

    name: str
    source: str
    dice: float
    ios: float
    iom: float
    recipe: str = "paper"

    def to_dict(self) -> dict:
        return asdict(self)


def kept_frames(dice_gt: np.ndarray, min_dice: float | None = None) -> tuple[np.ndarray, float]:
    """Which frames set the thresholds (ground-truth dice above the cut), and the cut: the median unless given.

    When more than half of the frames tie at the best fit (a map edge tolerance scores most frames of a good map
    dice 1), none lies above the median; the frames at it are then the better half, and are kept.
    """
    dice_gt = np.asarray(dice_gt, dtype=float)
    finite = dice_gt[np.isfinite(dice_gt)]
    cut = float(min_dice) if min_dice is not None else (float(np.median(finite)) if len(finite) else math.nan)
    with np.errstate(invalid="ignore"):
        kept = np.isfinite(dice_gt) & (dice_gt > cut)
        if min_dice is None and len(finite) and not kept.any():
            kept = np.isfinite(dice_gt) & (dice_gt >= cut)
    return kept, cut


def _rounded(value: float) -> float:
    return round(value, DIGITS) if math.isfinite(value) else math.nan


def threshold_sets(boxes: dict[str, BoxStats]) -> tuple[ThresholdSet, ThresholdSet]:
    """The error set (lower whiskers) and the warn set (lower quartiles) of the ground truth's boxes.

    With few frames the lower whisker can lie above the lower quartile (the points between are outliers); the
    error threshold is then the quartile, as the node requires error <= warn.
    """
    lower = {m: _rounded(min(boxes[m].lower_whisker, boxes[m].q1)) for m in METRICS}
    quartile = {m: _rounded(boxes[m].q1) for m in METRICS}
    error = ThresholdSet("error", "lower whisker", lower["dice"], lower["ios"], lower["iom"])
    warn = ThresholdSet("warn", "lower quartile", quartile["dice"], quartile["ios"], quartile["iom"])
    return error, warn


@dataclass(frozen=True)
class Calibrated:
    """What a study's thresholds hold for besides the alarms: the grid, occluders, map-edge tolerance, coverage
    radius (the frames left unjudged) and ROI (``roi_mask`` as the file should name it: the node reads a relative
    one from the file's folder)."""

    grid: BevGrid
    occluders: str
    edge_tolerance: float
    coverage_radius: float
    roi_mask: str | None


def parameters(error: ThresholdSet, warn: ThresholdSet, calibrated: Calibrated) -> dict:
    """The node's parameters the thresholds hold for: the alarms, and what they were calibrated with."""
    alarms = {f"{m}_{level.name}": float(getattr(level, m)) for m in ("ios", "iom", "dice") for level in (warn, error)}
    grid, roi_mask = calibrated.grid, calibrated.roi_mask
    params: dict = {
        "occluders": calibrated.occluders,
        "edge_tolerance": float(calibrated.edge_tolerance),
        "coverage_radius_m": float(calibrated.coverage_radius),
        "bev": {"x_min": grid.x_min, "x_max": grid.x_max, "half_width": grid.half_width, "cell": grid.cell},
        "alarms": alarms,
    }
    if roi_mask is not None:
        params["roi"] = {"mask_file": roi_mask}
    return {NODE: {"ros__parameters": params}}


def thresholds_yaml(error: ThresholdSet, warn: ThresholdSet, calibrated: Calibrated, header: str) -> str:
    """``thresholds.yaml``: a ROS parameters file (``--ros-args --params-file``), ``header`` as its comment."""
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    params = parameters(error, warn, calibrated)
    return comment + yaml.safe_dump(params, sort_keys=False)
