"""The image→grid warp into the bird's-eye view (the grid itself and its convention: :mod:`.grid`)."""

from __future__ import annotations

from functools import cached_property

import cv2
import numpy as np

from ..errors import DatasetError
from .camera import CameraModel
from .grid import BevGrid as BevGrid  # where most modules import it from
from .roi import Roi

#: Label written where a cell sees nothing (unlabeled: outside the evaluation).
OUTSIDE_LABEL = 0


class BevWarp:
    """Image → grid inverse perspective mapping on the ground plane, precomputed once.

    For each cell centre the camera gives the pixel that sees it; cells behind the
    camera, outside the image or outside the ROI point nowhere and read
    :data:`OUTSIDE_LABEL`. The per-frame work is one nearest-neighbour ``cv2.remap``
    with fixed-point maps.
    """

    def __init__(
        self, camera: CameraModel, image_size: tuple[int, int], grid: BevGrid | None = None, roi: Roi | None = None
    ) -> None:
        width, height = (int(s) for s in image_size)
        if camera.image_size != (width, height):
            camera = camera.scaled(width, height)
        self.camera = camera
        self.image_size = (width, height)
        self.grid = grid or BevGrid()
        self.roi_mask = None if roi is None else roi.resized(width, height)
        x, y = self.grid.centres()
        ground = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
        u, v, valid = camera.project(ground)
        if self.roi_mask is not None:
            iu = np.clip(np.rint(u[valid]), 0, width - 1).astype(np.intp)
            iv = np.clip(np.rint(v[valid]), 0, height - 1).astype(np.intp)
            valid[np.flatnonzero(valid)] = self.roi_mask[iv, iu]
        map_x = np.where(valid, u, -10.0).astype(np.float32).reshape(self.grid.shape)
        map_y = np.where(valid, v, -10.0).astype(np.float32).reshape(self.grid.shape)
        self._map, _ = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2, nninterpolation=True)
        #: Cells that project into the image, in front of the camera, inside the ROI.
        self.visible = valid.reshape(self.grid.shape)
        self.visible.flags.writeable = False

    def warp(self, labels: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """A label image (H×W, ``image_size``) → labels per grid cell (``grid.shape``, same dtype)."""
        if labels.shape[:2] != (self.image_size[1], self.image_size[0]):
            raise DatasetError(
                f"label image is {labels.shape[1]}×{labels.shape[0]}, the warp was built for "
                f"{self.image_size[0]}×{self.image_size[1]}"
            )
        return cv2.remap(
            np.ascontiguousarray(labels),
            self._map,
            None,
            cv2.INTER_NEAREST,
            dst=out,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=OUTSIDE_LABEL,
        )

    @cached_property
    def image_to_grid(self) -> np.ndarray:
        """Fixed-point remap table image → grid: for each pixel the cell its ground point falls in.

        Pixels above the horizon, or whose ground point is off the grid, point outside
        (read 0). Used to draw grid results back into the camera view; built on first use.
        """
        width, height = self.image_size
        map_x = np.full((height, width), -10.0, dtype=np.float32)
        map_y = np.full((height, width), -10.0, dtype=np.float32)
        u = np.arange(width, dtype=np.float64)
        for top in range(0, height, 128):  # blocks of rows keep the float64 temporaries small
            rows = slice(top, min(top + 128, height))
            uu, vv = np.meshgrid(u, np.arange(rows.start, rows.stop, dtype=np.float64))
            x, y, down = self.camera.ground_points(uu, vv)
            col, row = self.grid.to_pixel(np.where(down, x, np.nan), np.where(down, y, np.nan))
            with np.errstate(invalid="ignore"):
                inside = (
                    down & (col >= -0.5) & (col < self.grid.cols - 0.5) & (row >= -0.5) & (row < self.grid.rows - 0.5)
                )
            if self.roi_mask is not None:
                inside &= self.roi_mask[rows]
            map_x[rows][inside] = col[inside]
            map_y[rows][inside] = row[inside]
        table, _ = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2, nninterpolation=True)
        return table

    def to_image(self, grid_values: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Per-cell values (``grid.shape``) → per-pixel values in the camera image (0 off the grid)."""
        return cv2.remap(
            grid_values,
            self.image_to_grid,
            None,
            cv2.INTER_NEAREST,
            dst=out,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
