"""A static region of interest in the camera image.

Real networks have no ego-vehicle class: the hood at the bottom of a Cityscapes
frame comes out as car, person and road (see the PIDNet predictions). A fixed ROI
removes it, and everything else the camera always sees but that is not the scene,
from the evaluation. The ROI is defined once at some image size and resampled to
the size of each mask (a network may run at 1024×512).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import ConfigError


class Roi:
    """A boolean mask, True inside the region of interest, at its own image size."""

    def __init__(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask)
        if mask.ndim != 2 or mask.size == 0:
            raise ConfigError(f"ROI mask must be a non-empty H×W image, got shape {mask.shape}")
        self.mask = mask.astype(bool)
        if not self.mask.any():
            raise ConfigError("ROI is empty: no pixel is inside the region of interest")

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) the ROI was defined at."""
        return (self.mask.shape[1], self.mask.shape[0])

    @classmethod
    def from_mask(cls, source: str | Path | np.ndarray) -> Roi:
        """From a mask image (a PNG path or an array): any non-zero pixel is inside."""
        image = source if isinstance(source, np.ndarray) else cv2.imread(str(source), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ConfigError(f"cannot read ROI mask {source}")
        inside = image != 0
        return cls(np.asarray(inside.any(axis=2)) if inside.ndim == 3 else inside)

    @classmethod
    def from_rows(cls, image_size: tuple[int, int], top: int = 0, bottom: int | None = None) -> Roi:
        """Rows ``top`` ≤ v < ``bottom`` of a ``image_size`` (w, h) image, e.g. all rows above the hood."""
        width, height = image_size
        bottom = height if bottom is None else bottom
        if not 0 <= top < bottom <= height:
            raise ConfigError(f"ROI rows [{top}, {bottom}) do not fit an image of height {height}")
        mask = np.zeros((height, width), dtype=bool)
        mask[top:bottom] = True
        return cls(mask)

    def resized(self, width: int, height: int) -> np.ndarray:
        """The mask resampled (nearest neighbour) to a ``width`` × ``height`` image."""
        if (width, height) == self.image_size:
            return self.mask
        resized = cv2.resize(self.mask.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST)
        return resized.astype(bool)
