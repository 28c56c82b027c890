"""The bird's-eye-view grid: a metric grid on the ground in the vehicle frame.

The grid is drawn as an image with forward up and left on the left: row 0 is the
far edge (x = x_max), column 0 the left edge (y = +half_width). Cell (row i,
column j) has its centre at x = x_max − (i + ½)·cell, y = half_width − (j + ½)·cell.
Every other module (map raster, overlays, localization) places things in the grid
through :meth:`BevGrid.to_pixel` so the convention lives here only.

Defaults (docs/validation.md, *BEV defaults*): 5–40 m forward, ±18 m, 0.2 m cells. A
Cityscapes camera (1.2 m high, fy ≈ 2265 px, pitch ≈ 0.04) first sees the ground
6 m ahead of the rear axle; at 40 m one image row spans 0.53 m of ground, about
the uncertainty of an OSM road width, and the image is ±17.8 m wide there.

Apart from the warp (:mod:`.bev`) so that the command line reads the grid's
defaults without importing OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ConfigError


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
