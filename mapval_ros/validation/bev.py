"""The bird's-eye view: a metric grid on the ground in the vehicle frame, and the image→grid warp.

The grid is drawn as an image with forward up and left on the left: row 0 is the
far edge (x = x_max), column 0 the left edge (y = +half_width). Cell (row i,
column j) has its centre at x = x_max − (i + ½)·cell, y = half_width − (j + ½)·cell.
Every other module (map raster, overlays, localization) places things in the grid
through :meth:`BevGrid.to_pixel` so the convention lives here only.

Defaults (docs/validation.md, *BEV defaults*): 5–40 m forward, ±18 m, 0.2 m cells. A
Cityscapes camera (1.2 m high, fy ≈ 2265 px, pitch ≈ 0.04) first sees the ground
6 m ahead of the rear axle; at 40 m one image row spans 0.53 m of ground, about
the uncertainty of an OSM road width, and the image is ±17.8 m wide there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ..errors import ConfigError, DatasetError
from .camera import CameraModel
from .roi import Roi

#: Label written where a cell sees nothing (unlabeled: outside the evaluation).
OUTSIDE_LABEL = 0


@dataclass(frozen=True)
class BevGrid:
    """A ground grid in the vehicle frame (x forward, y left, metres) with square cells."""

    x_min: float = 5.0
    x_max: float = 40.0
    half_width: float = 18.0
    cell: float = 0.2

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.half_width, self.cell)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"BEV grid values must be finite, got {values}")
        if self.cell <= 0 or self.half_width <= 0 or self.x_max <= self.x_min:
            raise ConfigError(f"BEV grid needs cell > 0, half width > 0 and x_max > x_min, got {values}")
        for name, length in (("forward range", self.x_max - self.x_min), ("width", 2 * self.half_width)):
            cells = length / self.cell
            if abs(cells - round(cells)) > 1e-6:
                raise ConfigError(f"BEV {name} {length:g} m is not a whole number of {self.cell:g} m cells")
        if self.rows * self.cols > 25_000_000:
            raise ConfigError(f"BEV grid of {self.rows}×{self.cols} cells is too large")

    @classmethod
    def parse(cls, text: str) -> BevGrid:
        """From ``"XMIN,XMAX,HALFWIDTH,CELL"`` in metres (the ``--bev`` option)."""
        try:
            values = [float(part) for part in text.split(",")]
        except ValueError:
            values = []
        if len(values) != 4:
            raise ConfigError(f"BEV grid must be XMIN,XMAX,HALFWIDTH,CELL in metres, got {text!r}")
        return cls(*values)

    @cached_property
    def rows(self) -> int:
        return int(round((self.x_max - self.x_min) / self.cell))

    @cached_property
    def cols(self) -> int:
        return int(round(2 * self.half_width / self.cell))

    @cached_property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def cell_area(self) -> float:
        """Ground area of one cell, m²: every cell has the same, so counts are areas."""
        return self.cell * self.cell

    @property
    def reach_m(self) -> float:
        """Distance from the vehicle origin to the farthest grid corner: how far the map must reach around a pose."""
        return math.hypot(max(abs(self.x_min), abs(self.x_max)), self.half_width)

    def to_pixel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle (x, y) metres → grid (column, row) coordinates, cell centres at integers."""
        col = (self.half_width - np.asarray(y, dtype=np.float64)) / self.cell - 0.5
        row = (self.x_max - np.asarray(x, dtype=np.float64)) / self.cell - 0.5
        return col, row

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle x and y of every cell centre, each of ``shape``."""
        x = self.x_max - (np.arange(self.rows) + 0.5) * self.cell
        y = self.half_width - (np.arange(self.cols) + 0.5) * self.cell
        return np.broadcast_to(x[:, None], self.shape), np.broadcast_to(y[None, :], self.shape)

    def corners(self) -> np.ndarray:
        """The grid's outline in the vehicle frame, (4, 2): near-left, far-left, far-right, near-right."""
        return np.array(
            [
                [self.x_min, self.half_width],
                [self.x_max, self.half_width],
                [self.x_max, -self.half_width],
                [self.x_min, -self.half_width],
            ]
        )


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
