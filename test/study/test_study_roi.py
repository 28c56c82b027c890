"""The ROI the study learns: the hood and borders from the ground truth, a network's constant hood from the
predictions, and the study's roi.png that thresholds.yaml names."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from mapval_ros.study.learned_roi import MIN_CONSTANT_FRAMES, constant_mask, learn_roi, never_ground_mask
from mapval_ros.validation.labels import EGO_VEHICLE, NAME_TO_ID

ROAD, CAR, SKY, BORDER = NAME_TO_ID["road"], NAME_TO_ID["car"], NAME_TO_ID["sky"], NAME_TO_ID["rectification border"]


def _scene(rng: np.random.Generator, h: int = 40, w: int = 80) -> np.ndarray:
    """Sky above, a random mix of road and car below (a different scene each frame)."""
    labels = np.where(rng.random((h, w)) < 0.5, ROAD, CAR).astype(np.uint8)
    labels[:10] = SKY
    return labels


def test_pixels_that_are_ego_vehicle_or_border_in_most_frames_are_outside() -> None:
    rng = np.random.default_rng(0)
    stack = []
    for i in range(9):
        gt = _scene(rng)
        gt[32:] = EGO_VEHICLE  # the hood, every frame
        gt[:, :2] = BORDER
        if i < 4:
            gt[25:32, 30:50] = EGO_VEHICLE  # a mirror seen in 4 of 9 frames only: not most
        stack.append(gt)
    outside = never_ground_mask(stack)
    assert outside[32:].all() and outside[:, :2].all()
    assert not outside[10:32, 2:].any()  # the sky is not ground either, but it is a label of the scene
    roi = learn_roi(stack, [])
    assert roi is not None and roi.mask.shape == (40, 80) and roi.mask.sum() == (40 - 8) * 78


def test_a_hood_the_network_paints_the_same_in_every_frame_is_outside() -> None:
    rng = np.random.default_rng(1)
    stack = []
    for _ in range(MIN_CONSTANT_FRAMES):
        pred = _scene(rng)
        pred[34:, :40], pred[34:, 40:] = ROAD, CAR  # a real network's hood: road and car, never ego
        stack.append(pred)
    outside = constant_mask(stack)
    assert outside[34:].all() and outside[:10].all()  # the hood, and the sky that is sky in every frame
    assert not outside[10:34].any()
    assert not constant_mask(stack[: MIN_CONSTANT_FRAMES - 1]).any()  # too few frames to tell a hood from a street
    roi = learn_roi([], stack)
    assert roi is not None and not roi.mask[34:].any() and roi.mask[10:34].all()


def test_nothing_constant_and_no_ego_needs_no_roi() -> None:
    rng = np.random.default_rng(2)
    stack = [_scene(rng) for _ in range(5)]
    for gt in stack:
        gt[:10] = rng.integers(ROAD, CAR + 1, (10, 80))
    assert learn_roi(stack, []) is None


def test_the_study_writes_its_roi_and_the_thresholds_name_it(clean_report: Path) -> None:
    mask = cv2.imread(str(clean_report / "roi.png"), cv2.IMREAD_UNCHANGED)
    assert mask is not None and mask.shape == (128, 256) and set(np.unique(mask)) == {0, 255}
    assert not mask[-1].any() and not mask[60, 0] and mask[60, 1:-1].all()  # hood and border out, the street in
    params = yaml.safe_load((clean_report / "thresholds.yaml").read_text())["mapval_validator"]["ros__parameters"]
    assert params["roi"]["mask_file"] == "roi.png"  # beside the file: the node reads it from there
