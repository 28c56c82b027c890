"""The camera's region of interest, learned from the drive: what the camera always sees that is not the scene.

- From the ground truth: a pixel is outside when in most frames its label never
  shows ground (ego vehicle, rectification border, out of roi, unlabeled:
  :data:`~mapval_ros.validation.labels.NEVER_GROUND`) — the hood and the borders.
- From the predictions, where there is no ground truth: real networks have no ego
  class and paint the hood as road or car, the same in every frame. A pixel whose
  predicted label is the same in every frame of a drive shows nothing of the
  scene and is outside. The rule is for predictions only: over a short drive the
  street just ahead is road in every frame too (on the tests' 26 generated frames
  it cut the road 5–8 m ahead out), which the ground truth tells from a hood; and it
  waits for :data:`MIN_CONSTANT_FRAMES` frames.

The study learns it from up to :data:`SAMPLE_FRAMES` frames spread over the drive
(decoding every frame twice would cost the study a tenth of its time), writes it
as ``roi.png`` and measures every frame with it, so the thresholds hold for the
ROI the node is given.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..dataset import FrameRef, read_label_png
from ..errors import DatasetError, MapvalError
from ..validation.labels import NEVER_GROUND
from ..validation.roi import Roi

FILE = "roi.png"
#: Frames the ROI is learned from, spread evenly over the drive.
SAMPLE_FRAMES = 40
#: A pixel is outside when it never shows ground in more than this share of the frames.
MOST = 0.5
#: Predictions constant over fewer frames than this say nothing about the hood.
MIN_CONSTANT_FRAMES = 20


def never_ground_mask(ground_truth: Sequence[np.ndarray]) -> np.ndarray:
    """True where the ground truth's label never shows ground in most frames (one H×W labelIds image each)."""
    counts = np.zeros(ground_truth[0].shape, dtype=np.int32)
    for labels in ground_truth:
        counts += NEVER_GROUND[labels]
    return counts > MOST * len(ground_truth)


def constant_mask(predictions: Sequence[np.ndarray]) -> np.ndarray:
    """True where every prediction has the same label; all False below :data:`MIN_CONSTANT_FRAMES` frames."""
    first = predictions[0]
    if len(predictions) < MIN_CONSTANT_FRAMES:
        return np.zeros(first.shape, dtype=bool)
    same = np.ones(first.shape, dtype=bool)
    for labels in predictions[1:]:
        same &= labels == first
    return same


def learn_roi(ground_truth: Sequence[np.ndarray], predictions: Sequence[np.ndarray]) -> Roi | None:
    """The ROI from the ground truth, or from the predictions when there is none; None when there are no frames
    or nothing is left out (no ROI is needed)."""
    if ground_truth:
        outside = never_ground_mask(ground_truth)
    elif predictions:
        outside = constant_mask(predictions)
    else:
        return None
    if not outside.any():
        return None
    return Roi(~outside)


def sample(frames: Sequence[FrameRef], count: int = SAMPLE_FRAMES) -> list[FrameRef]:
    """Up to ``count`` frames spread evenly over ``frames`` (in name order)."""
    ordered = sorted(frames, key=lambda f: f.name)
    if len(ordered) <= count:
        return ordered
    return [ordered[i] for i in np.linspace(0, len(ordered) - 1, count).round().astype(int)]


def learn_from_frames(frames: Sequence[FrameRef], predictions: dict[str, Path], encoding: str) -> Roi | None:
    """The ROI learned from a sample of the frames (None when no ROI is needed). Frames whose files cannot be
    read, or whose size differs from the first, are left out (the study reports them when it reaches them)."""
    chosen = sample(frames)
    truths = _stack([f.label_ids for f in chosen if f.label_ids is not None], "labelIds")
    if truths:  # the ground truth decides; the predictions are decoded only without it
        return learn_roi(truths, [])
    return learn_roi([], _stack([predictions[f.name] for f in chosen if f.name in predictions], encoding))


def _stack(paths: Sequence[Path], encoding: str) -> list[np.ndarray]:
    """The label images that decode, of the first one's size."""
    stack: list[np.ndarray] = []
    for path in paths:
        try:
            labels = read_label_png(path, encoding)
        except MapvalError:
            continue
        if not stack or labels.shape == stack[0].shape:
            stack.append(labels)
    return stack


def write_roi(roi: Roi, out: Path) -> None:
    """``roi.png``: 255 inside, 0 outside, at the frames' size."""
    partial = out.with_name(f".{out.stem}.{os.getpid()}.partial{out.suffix}")  # whole or not at all
    if not cv2.imwrite(str(partial), roi.mask.astype(np.uint8) * 255):
        partial.unlink(missing_ok=True)
        raise DatasetError(f"cannot write {out}")
    os.replace(partial, out)
