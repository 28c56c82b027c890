"""Example panels of the worst reported frames (paper Fig. 12): camera view, BEV overlay, identified vs true error.

The frames are validated again here, at the pose the study stored, with the
overlays the validator draws for the node and ``mapval validate --overlays``.
The third panel colours BEV cells by agreement: identified and true (green),
identified only (the error colour: a map error or a missed truth), true only
(blue: an error the map cannot show).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..dataset import FrameRef, check_frame, read_image, read_label_png
from ..errors import DatasetError
from ..geo import GeoPose
from ..validation.palette import FALSE_NEGATIVE, FALSE_POSITIVE, NOT_VISIBLE
from .analysis import Analysis
from .classify import BOTH, FN, FP
from .config import StudyConfig
from .frame import StudyContext
from .pixels import ratio, true_errors
from .plots import plt, save
from .record import FrameRecord

BOTH_COLOUR = (40, 160, 60)
TRUE_ONLY = (60, 110, 230)
BACKGROUND = (255, 255, 255)


def worst(analysis: Analysis, count: int) -> list[tuple[int, str]]:
    """Up to ``count`` kept frames reported with false-positive road and as many with false-negative road, lowest
    prediction dice first: (record index, type)."""
    types = analysis.reported(analysis.error)
    dice = analysis.values["dice_pred"]
    chosen: list[tuple[int, str]] = []
    for group in ((FP, BOTH), (FN, BOTH)):
        candidates = [i for i in np.argsort(dice, kind="stable") if analysis.kept[i] and types[i] in group]
        chosen += [(int(i), types[i]) for i in candidates if all(i != c for c, _ in chosen)][:count]
    return chosen


def agreement_image(
    identified_fp: np.ndarray, identified_fn: np.ndarray, true_fp: np.ndarray, true_fn: np.ndarray, visible: np.ndarray
) -> np.ndarray:
    """BEV RGB: identified ∩ true, identified only (FP/FN colour), true only, the rest white, unseen grey."""
    image = np.full(visible.shape + (3,), BACKGROUND, dtype=np.uint8)
    image[~visible] = NOT_VISIBLE
    identified = identified_fp | identified_fn
    true = true_fp | true_fn
    image[true & ~identified] = TRUE_ONLY
    image[identified_fp & ~true] = FALSE_POSITIVE
    image[identified_fn & ~true] = FALSE_NEGATIVE
    image[identified & true] = BOTH_COLOUR
    return image


def draw_worst(
    config: StudyConfig,
    analysis: Analysis,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    folder: Path,
    count: int,
) -> list[tuple[str, str, str]]:
    """Panels of :func:`worst` as ``example_<frame>.png``; returns (file, frame, type) for the report."""
    chosen = worst(analysis, count) if count > 0 else []
    if not chosen:
        return []
    by_name = {f.name: f for f in frames}
    context = StudyContext(config)
    shown = []
    for index, kind in chosen:
        record = analysis.records[index]
        try:
            file = _panel(context, by_name[record.frame], predictions[record.frame], record, kind, folder)
        except DatasetError as exc:  # a file changed since the frame was studied
            print(f"mapval study: warning: no example panel for {record.frame}: {exc}")
            continue
        shown.append((file, record.frame, kind))
    return shown


def _panel(
    context: StudyContext, frame: FrameRef, prediction: Path, record: FrameRecord, kind: str, folder: Path
) -> str:
    check = check_frame(frame, prediction, vehicle=False)
    assert frame.label_ids is not None  # check_frame raised otherwise
    gt = read_label_png(frame.label_ids, "labelIds")
    pred = read_label_png(prediction, context.config.label_encoding)
    rgb = read_image(frame.image) if frame.image is not None else None
    if rgb is not None and rgb.shape[:2] != pred.shape:
        rgb = cv2.resize(rgb, (pred.shape[1], pred.shape[0]), interpolation=cv2.INTER_AREA)
    pose = GeoPose.from_compass(record.number("lat"), record.number("lon"), record.number("heading_deg"))
    tile = context.maps[int(record.number("map"))].tiles.around(pose)
    validator = context.validators.get(check.camera, (pred.shape[1], pred.shape[0]))
    result = validator.validate(pred, tile, pose, overlay=True, camera_overlay=True, rgb=rgb)
    truth = context.validators.get(check.camera, (gt.shape[1], gt.shape[0])).bev_frame(gt)
    true_fp, true_fn = true_errors(truth, result.frame)
    agreement = agreement_image(result.errors.fp, result.errors.fn, true_fp, true_fn, validator.visible)
    hit = np.count_nonzero((result.errors.fp & true_fp) | (result.errors.fn & true_fn))
    precision = float(ratio(hit, np.count_nonzero(result.errors.fp | result.errors.fn)))
    recall = float(ratio(hit, np.count_nonzero(true_fp | true_fn)))
    m = result.metrics
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), gridspec_kw={"width_ratios": [2.0, 1.0, 1.0]})
    for ax, image, title in (
        (axes[0], result.camera_overlay, "camera view: prediction, map error regions"),
        (axes[1], result.bev_overlay, "BEV overlay"),
        (axes[2], agreement, "identified (green: also true) / true only (blue)"),
    ):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(
        f"{frame.name}: {kind}; IoS {m.ios:.3f}, IoM {m.iom:.3f}, dice {m.dice:.3f}; "
        f"pixel precision {precision:.2f}, recall {recall:.2f}",
        fontsize=10,
    )
    fig.tight_layout()
    name = f"example_{frame.name}.png"
    save(fig, folder / name)
    return name
