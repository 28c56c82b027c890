"""What a frame's files say, checked against each other before any is decoded.

Every command that reads frames (validate, localize, the converter) calls
:func:`check_frame` and skips a frame that fails, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, overload

from ..errors import DatasetError
from ..validation.camera import CameraModel
from .cityscapes import FrameRef
from .images import png_size
from .vehicle import VehicleState, read_vehicle

#: A label image may be its camera calibration's size or smaller by an integer factor up to this
#: (a network's 1024×512 output of a 2048×1024 camera; 128×64 at most 16× smaller).
MAX_LABEL_DOWNSCALE = 16


@dataclass(frozen=True)
class FrameCheck:
    """A frame whose files passed :func:`check_frame`: its calibration and (when asked) its vehicle state."""

    camera: CameraModel
    vehicle: VehicleState | None


@dataclass(frozen=True)
class VehicleFrameCheck(FrameCheck):
    """A frame checked with its vehicle JSON (:func:`check_frame`'s default): the state is there."""

    vehicle: VehicleState


@overload
def check_frame(
    frame: FrameRef, prediction: Path | None = None, *, ground_truth: bool = True, vehicle: Literal[True] = True
) -> VehicleFrameCheck: ...
@overload
def check_frame(
    frame: FrameRef, prediction: Path | None = None, *, ground_truth: bool = True, vehicle: bool
) -> FrameCheck: ...
def check_frame(
    frame: FrameRef, prediction: Path | None = None, *, ground_truth: bool = True, vehicle: bool = True
) -> FrameCheck:
    """Check what a frame's files say before any is decoded; raise DatasetError (or CalibrationError) with the reason.

    - the camera JSON: present, and a calibration that projects (:class:`CameraModel`);
    - the vehicle JSON (with ``vehicle``): present and plausible (:func:`read_vehicle`);
    - the ground truth (with ``ground_truth``) and ``prediction``: PNG files of the
      calibrated size or smaller by an integer factor up to :data:`MAX_LABEL_DOWNSCALE`;
      the ground truth is also the size of the frame's camera image (Cityscapes
      labels every pixel of it), a prediction that size or a downscale of it.

    The label values themselves are checked where they are decoded (:func:`read_label_png`).
    """
    if frame.camera is None:
        raise DatasetError(f"no camera JSON for {frame.name}")
    camera = CameraModel.from_json(frame.camera)
    state = None
    if vehicle:
        if frame.vehicle is None:
            raise DatasetError(f"no vehicle JSON for {frame.name}")
        state = read_vehicle(frame.vehicle)
    image_size = _image_size(frame)
    if ground_truth:
        if frame.label_ids is None:
            raise DatasetError(f"no gtFine labelIds for {frame.name}")
        size = _check_label_size(frame.label_ids, camera)
        if image_size is not None and size != image_size:
            raise DatasetError(
                f"{frame.label_ids}: ground truth is {size[0]}×{size[1]} but its camera image "
                f"{frame.image} is {image_size[0]}×{image_size[1]}"
            )
    if prediction is not None:
        size = _check_label_size(prediction, camera)
        if image_size is not None and _downscale(size, image_size) is None:
            raise DatasetError(
                f"{prediction}: prediction is {size[0]}×{size[1]}, not the size of the camera image "
                f"{frame.image} ({image_size[0]}×{image_size[1]}) or an integer downscale of it"
            )
    return FrameCheck(camera, None) if state is None else VehicleFrameCheck(camera, state)


def _image_size(frame: FrameRef) -> tuple[int, int] | None:
    """The camera image's size, or None where the frame has none or it is unreadable (it is not needed then)."""
    if frame.image is None:
        return None
    try:
        return png_size(frame.image)
    except DatasetError:
        return None


def _downscale(size: tuple[int, int], full: tuple[int, int]) -> int | None:
    """k when ``size`` is ``full`` divided by an integer k ≤ MAX_LABEL_DOWNSCALE on both axes, else None."""
    (w, h), (fw, fh) = size, full
    k = fw // w
    return k if 1 <= k <= MAX_LABEL_DOWNSCALE and w * k == fw and h * k == fh else None


def _check_label_size(path: Path, camera: CameraModel) -> tuple[int, int]:
    size = png_size(path)
    if _downscale(size, camera.image_size) is None:
        w, h = camera.image_size
        raise DatasetError(
            f"{path}: label image is {size[0]}×{size[1]}, not the calibrated {w}×{h} or that divided "
            f"by an integer up to {MAX_LABEL_DOWNSCALE}"
        )
    return size
