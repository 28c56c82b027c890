"""The threshold sets a study derives or applies, and which of them it reports and writes to ``thresholds.yaml``.

- ``false-alarm-rate`` (default): the error set that keeps the clean ground
  truth's false-alarm rate on new frames within the chosen rate with
  :data:`~.calibration.CONFIDENCE`, fit on every studied frame
  (:mod:`.calibration`), the warn set at :data:`~.calibration.WARN_FACTOR` times
  that rate;
- ``paper``: the paper's recipe, lower whisker and lower quartile of the kept
  frames' boxes (:func:`~.thresholds.threshold_sets`);
- ``file`` (``--thresholds FILE``): the set of another study's ``thresholds.yaml``,
  applied as it is; nothing is fit on the frames it judges.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ConfigError
from .calibration import ALARM_METRICS, DEFAULT_RATE, WARN_FACTOR, Calibration, Metrics, Thresholds, calibrate
from .thresholds import METRICS, NODE, BoxStats, ThresholdSet, kept_frames, threshold_sets

RATE, PAPER, FILE = "false-alarm-rate", "paper", "file"
#: What ``--thresholds-from`` takes.
RECIPES = (RATE, PAPER)
#: The map-edge tolerance (m, :class:`~mapval_ros.validation.metrics.EdgeTolerance`) each recipe calibrates with
#: unless told: the paper's recipe the paper's metrics; the false-alarm-rate recipe the tolerance that typed the most
#: errors on a second drive with its clean frames within the rate (docs/study.md, *Map-edge tolerance*).
EDGE_TOLERANCE = {RATE: 1.0, PAPER: 0.0}


@dataclass(frozen=True)
class ThresholdChoice:
    """Which set the study writes and reports by: derived by ``recipe`` at ``rate``, or ``applied`` from a file."""

    recipe: str = RATE
    rate: float = DEFAULT_RATE
    applied: tuple[ThresholdSet, ThresholdSet] | None = None
    applied_from: str = ""

    def __post_init__(self) -> None:
        if self.recipe not in (*RECIPES, FILE):
            raise ConfigError(f"thresholds come from one of {', '.join(RECIPES)}, not {self.recipe!r}")
        if not (0.0 < self.rate < 1.0):
            raise ConfigError(f"the false-alarm rate must be in (0, 1), got {self.rate}")
        if (self.recipe == FILE) != (self.applied is not None):
            raise ConfigError("applied thresholds need the recipe 'file', and it needs them")


def rate_sets(metrics: Metrics, rate: float) -> tuple[ThresholdSet, ThresholdSet, Calibration]:
    """The error set at ``rate``, the warn set at :data:`WARN_FACTOR` × ``rate`` (never below the error set)."""
    error_fit = calibrate(metrics, rate)
    warn_fit = calibrate(metrics, min(WARN_FACTOR * rate, 0.5))
    error = _set("error", f"false-alarm rate {rate:g}", error_fit.thresholds)
    warn = _set("warn", f"false-alarm rate {min(WARN_FACTOR * rate, 0.5):g}", warn_fit.thresholds)
    warn = replace(warn, **{m: max(getattr(warn, m), getattr(error, m)) for m in ALARM_METRICS})
    return error, warn, error_fit


def _set(name: str, source: str, thresholds: Thresholds) -> ThresholdSet:
    return ThresholdSet(name, source, thresholds["dice"], thresholds["ios"], thresholds["iom"], RATE)


def paper_fit(dice_gt: np.ndarray, metrics: Metrics, min_dice: float | None) -> Callable[[np.ndarray], Thresholds]:
    """The paper's error set fit on the frames of a mask (for :func:`~.calibration.cross_validate`)."""

    def fit(train: np.ndarray) -> Thresholds:
        kept, _ = kept_frames(np.where(train, dice_gt, np.nan), min_dice)
        error, _ = threshold_sets({m: BoxStats.of(metrics[m][kept]) for m in METRICS})
        return {m: getattr(error, m) for m in ALARM_METRICS}

    return fit


def rate_fit(metrics: Metrics, rate: float) -> Callable[[np.ndarray], Thresholds]:
    """The false-alarm-rate error set fit on the frames of a mask."""
    return lambda train: calibrate({m: v[train] for m, v in metrics.items()}, rate).thresholds


def read_thresholds(path: Path) -> tuple[tuple[ThresholdSet, ThresholdSet], dict[str, Any]]:
    """The (error, warn) sets of a study's ``thresholds.yaml`` and its node parameters (``bev``, ``occluders``,
    ``edge_tolerance``, ``roi``); ConfigError, naming the file, for anything else."""
    try:
        params = yaml.safe_load(path.read_text(encoding="utf-8"))[NODE]["ros__parameters"]
        alarms = params["alarms"]
        values = {f"{m}_{level}": float(alarms[f"{m}_{level}"]) for m in METRICS for level in ("warn", "error")}
    except OSError as exc:
        raise ConfigError(f"cannot read thresholds {path}: {exc.strerror or exc}") from None
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not a thresholds.yaml of mapval study ({type(exc).__name__}: {exc})") from None
    for key, value in values.items():
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise ConfigError(f"{path}: alarms.{key} must be in [0, 1], got {value}")
    source = f"from {path}"
    error, warn = (
        ThresholdSet(level, source, values[f"dice_{level}"], values[f"ios_{level}"], values[f"iom_{level}"], FILE)
        for level in ("error", "warn")
    )
    if any(getattr(error, m) > getattr(warn, m) for m in METRICS):
        raise ConfigError(f"{path}: an error threshold is above its warn threshold")
    return (error, warn), params
