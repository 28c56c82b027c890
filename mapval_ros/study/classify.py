"""Frames reported as validation errors and their type: the node's rule, and the paper's (Sec. IV-B, Fig. 10).

**The node's rule** (:func:`node_types`, the study's ``reported``): a frame is
reported when any of IoS, IoM and dice is below its threshold, as the node flags
it before debouncing; ``fp`` when IoS is below, ``fn`` when IoM is, ``fp+fn`` when
both, ``dice`` when dice alone is. Undefined metrics are no evidence.

**The paper's rule** (:func:`error_types`, the curves of Fig. 10 and 11 against
``dice_pred,max``): a frame is reported when the prediction's dice is below the set's dice
threshold (the paper's ``dice_pred,max``); undefined dice is no evidence and
reports nothing. Its type: ``fp`` when IoS is below the set's IoS threshold
(false-positive road), ``fn`` when IoM is below its IoM threshold, ``fp+fn``
when both are. Shortfalls are measured in proportion to the threshold
(1 − value/threshold). Where thresholds are tight (a map that fits its ground
truth closely), a false-negative patch also costs IoS a little (TP shrinks) and a
frame's own map error a little IoM, so a shortfall below 1/:data:`DOMINANCE` of
the other's does not name a type. A frame whose dice is low while neither crosses
its threshold (both a little low) takes the type of the larger shortfall.
"""

from __future__ import annotations

import numpy as np

from .thresholds import ThresholdSet

NONE, FP, FN, BOTH, DICE = "none", "fp", "fn", "fp+fn", "dice"
TYPES = (FP, FN, BOTH)
#: What ``reported`` can say of a frame (the node's rule).
REPORTED = (NONE, FP, FN, BOTH, DICE)
#: A shortfall names a type beside a larger one only when at least 1/DOMINANCE of it.
DOMINANCE = 3.0


def node_types(dice: np.ndarray, ios: np.ndarray, iom: np.ndarray, thresholds: ThresholdSet) -> np.ndarray:
    """Each frame as the node judges it against one set: ``none``, ``fp``, ``fn``, ``fp+fn`` or ``dice``."""
    with np.errstate(invalid="ignore"):
        fp = np.asarray(ios, dtype=float) < thresholds.ios
        fn = np.asarray(iom, dtype=float) < thresholds.iom
        low_dice = np.asarray(dice, dtype=float) < thresholds.dice
    types = np.full(fp.shape, NONE, dtype=object)
    types[low_dice] = DICE
    types[fp] = FP
    types[fn] = FN
    types[fp & fn] = BOTH
    return types


def error_types(dice: np.ndarray, ios: np.ndarray, iom: np.ndarray, thresholds: ThresholdSet) -> np.ndarray:
    """The type of every frame (``none``, ``fp``, ``fn``, ``fp+fn``) against one threshold set, as a str array."""
    dice, ios, iom = (np.asarray(a, dtype=float) for a in (dice, ios, iom))
    with np.errstate(invalid="ignore", divide="ignore"):
        reported = dice < thresholds.dice
        ios_short = np.where(np.isfinite(ios), 1.0 - ios / thresholds.ios, -np.inf)
        iom_short = np.where(np.isfinite(iom), 1.0 - iom / thresholds.iom, -np.inf)
    larger = np.maximum(ios_short, iom_short)
    counts = (larger <= 0) | np.greater_equal(np.maximum(np.minimum(ios_short, iom_short), 0.0) * DOMINANCE, larger)
    fp_like = (ios_short >= iom_short) | ((ios_short > 0) & counts)
    fn_like = (iom_short >= ios_short) | ((iom_short > 0) & counts)
    types = np.full(dice.shape, NONE, dtype=object)
    types[reported & fp_like & ~fn_like] = FP
    types[reported & fn_like & ~fp_like] = FN
    types[reported & fp_like & fn_like] = BOTH
    return types


def reported_below(dice: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """For each threshold, how many frames have a dice below it (NaN never counts): non-decreasing in the threshold."""
    d = np.sort(np.asarray(dice, dtype=float)[np.isfinite(dice)])
    return np.searchsorted(d, np.asarray(thresholds, dtype=float), side="left")
