"""Identified against true error cells in the BEV (paper Sec. IV-C, Fig. 11).

*Identified* error cells come from the prediction against the map (the
validator's FP and FN regions); *true* error cells from the prediction against
the ground truth, both warped onto the same BEV grid:

- true FP: the prediction says road, the ground truth sees ground that is not road
  or something standing on it (any evaluated class but road);
- true FN: the ground truth says road, the prediction says anything evaluated but road
  (a car it imagines there too: the map cannot tell, and that shows in the recall).

Identified FP ⊆ prediction road and identified FN ⊆ prediction not road, and
likewise for the true ones, so the overall counts are the sums of the per-type
counts. Over a set of frames, precision = Σ hit / Σ identified and recall =
Σ hit / Σ true, per type and overall; an empty denominator gives NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..validation.metrics import BevFrame, ErrorMasks


@dataclass(frozen=True)
class PixelCounts:
    """Per frame: identified, true and both (hit) error cells, per error type."""

    ident_fp: int
    ident_fn: int
    true_fp: int
    true_fn: int
    hit_fp: int
    hit_fn: int


def true_errors(ground_truth: BevFrame, prediction: BevFrame) -> tuple[np.ndarray, np.ndarray]:
    """True FP and FN cells of a prediction against its ground truth (bool, grid shape)."""
    true_fp = prediction.road & ground_truth.evaluated & ~ground_truth.road
    true_fn = ground_truth.road & prediction.evaluated & ~prediction.road
    return true_fp, true_fn


def pixel_counts(ground_truth: BevFrame, prediction: BevFrame, identified: ErrorMasks) -> PixelCounts:
    """The counts of one frame: ``identified`` are the prediction's error regions against the map."""
    true_fp, true_fn = true_errors(ground_truth, prediction)
    return PixelCounts(
        int(np.count_nonzero(identified.fp)),
        int(np.count_nonzero(identified.fn)),
        int(np.count_nonzero(true_fp)),
        int(np.count_nonzero(true_fn)),
        int(np.count_nonzero(identified.fp & true_fp)),
        int(np.count_nonzero(identified.fn & true_fn)),
    )


def ratio(numerator: ArrayLike, denominator: ArrayLike) -> np.ndarray:
    """numerator / denominator elementwise, NaN where the denominator is 0."""
    numerator = np.asarray(numerator, dtype=float)
    denominator = np.asarray(denominator, dtype=float)
    out = np.full(np.broadcast(numerator, denominator).shape, np.nan)
    np.divide(numerator, denominator, out=out, where=denominator > 0)
    return out
