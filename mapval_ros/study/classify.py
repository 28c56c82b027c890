"""Frames reported as validation errors and their type (paper Sec. IV-B, Fig. 10).

A frame is reported when the prediction's dice is below the set's dice
threshold (the paper's ``dice_pred,max``); undefined dice is no evidence and
reports nothing. Its type: ``fp`` when IoS is below the set's IoS threshold
(false-positive road), ``fn`` when IoM is below its IoM threshold, ``fp+fn``
when both are. A frame whose dice is low while neither IoS nor IoM crosses its own
threshold (both a little low) takes the type of the one further below its
threshold in proportion.
"""
from __future__ import annotations

import numpy as np

from .thresholds import ThresholdSet

NONE, FP, FN, BOTH = "none", "fp", "fn", "fp+fn"
TYPES = (FP, FN, BOTH)


def error_types(dice: np.ndarray, ios: np.ndarray, iom: np.ndarray, thresholds: ThresholdSet) -> np.ndarray:
    """The type of every frame (``none``, ``fp``, ``fn``, ``fp+fn``) against one threshold set, as a str array."""
    dice, ios, iom = (np.asarray(a, dtype=float) for a in (dice, ios, iom))
    with np.errstate(invalid="ignore"):
        reported = dice < thresholds.dice
        low_ios = ios < thresholds.ios
        low_iom = iom < thresholds.iom
        ios_share = np.where(np.isfinite(ios), ios / thresholds.ios, np.inf)
        iom_share = np.where(np.isfinite(iom), iom / thresholds.iom, np.inf)
    fp_like = np.where(low_ios | low_iom, low_ios, ios_share < iom_share)
    fn_like = np.where(low_ios | low_iom, low_iom, ~(ios_share < iom_share))
    types = np.full(dice.shape, NONE, dtype=object)
    types[reported & fp_like & ~fn_like] = FP
    types[reported & fn_like & ~fp_like] = FN
    types[reported & fp_like & fn_like] = BOTH
    return types


def reported_below(dice: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """For each threshold, how many frames have a dice below it (NaN never counts): non-decreasing in the threshold."""
    d = np.sort(np.asarray(dice, dtype=float)[np.isfinite(dice)])
    return np.searchsorted(d, np.asarray(thresholds, dtype=float), side="left")
