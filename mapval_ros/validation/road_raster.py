"""The road raster of :mod:`~mapval_ros.validation.attribution`: per cell the widest map road holding its centre.

Filled from the crossings the map raster is filled from (:func:`~mapval_ros.validation.fov.scanline_crossings`
with a margin), so a cell is in a road exactly when its centre is, as in the map raster. Where
road areas overlap the cell goes to the road of highest rank: ranks are by width, so the
carriageway a side street's mouth runs into belongs to the main road. The tile raster
(:mod:`~mapval_ros.validation.tile_raster`) fills its blocks with it.

For false positives, a copy in cells of ``factor`` × ``factor`` BEV cells (a coarse cell holds
the highest rank among its fine cells) in which every road grows outward cell by cell (alternating
4- and 8-neighbour steps: distances within 8 % of Euclidean); a cell goes to the roads that reach
it in the fewest steps, the widest of them. A distance transform with labels
(``cv2.distanceTransformWithLabels``) on the BEV cells would cost more than the rest of the
validation, and several times the growth on the copy; there, the nearest road and the distance
limit are right to about one coarse cell.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from .bev import BevGrid
from .fov import Crossings


class RoadRaster:
    """Scratch rasters over ``grid`` grown by ``margin`` cells on every side (``margin`` a multiple of ``factor``).

    ``rank`` is (rows + 2·margin, cols + 2·margin) rounded up to whole coarse cells; ``near`` is its coarse copy.
    """

    def __init__(self, grid: BevGrid, margin: int, factor: int, max_distance_m: float) -> None:
        if margin % factor:
            raise ValueError(f"margin {margin} is not a whole number of {factor}-cell blocks")
        self.grid, self.margin, self.factor = grid, margin, factor
        k = factor
        self.outer_shape = (grid.rows + 2 * margin, grid.cols + 2 * margin)
        self.padded = (-(-self.outer_shape[0] // k) * k, -(-self.outer_shape[1] // k) * k)
        self.rank = np.zeros(self.padded, dtype=np.uint16)
        self._strip = np.empty((self.padded[0] // k, self.padded[1]), dtype=np.uint16)
        coarse = (self.padded[0] // k, self.padded[1] // k)
        self.near = np.empty(coarse, dtype=np.uint16)
        #: Growth steps to reach max_distance_m, alternately 4- and 8-neighbour (an octagon, within 8 % of a circle).
        self._steps = int(math.ceil(max_distance_m / (k * grid.cell) - 1e-9))
        self._grown = np.empty((self._steps + 1, *coarse), dtype=np.uint16)  # the copy after 0, 1, ... steps
        self._kernels = (cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)), np.ones((3, 3), dtype=np.uint8))
        #: The grid's cells in ``rank``, and its k × k blocks (the grid starts on a block corner) in ``near``.
        rows, cols = grid.shape
        self.inner = (slice(margin, margin + rows), slice(margin, margin + cols))
        b = margin // k
        self.inner_blocks = (slice(b, b + -(-rows // k)), slice(b, b + -(-cols // k)))

    def fill(self, crossings: Crossings | None, edge_road: np.ndarray, road_rank: NDArray[np.uint16]) -> None:
        """``rank``: per cell 0 (no road) or the highest rank of the roads holding its centre; ``edge_road`` is
        the road (an index into ``road_rank``) of each ring edge."""
        rank = self.rank
        rank.fill(0)
        if crossings is None:
            return
        # Each road's crossings in one row, left to right: its winding number is the running sum
        # (every row of a closed ring sums to zero), and the cells between a crossing where the
        # winding becomes nonzero and the next crossing are inside that road.
        width = self.outer_shape[1] + 1
        road = edge_road[crossings.edge]
        sort = np.argsort((road * self.outer_shape[0] + crossings.row) * width + crossings.first, kind="stable")
        winding = np.cumsum(crossings.weight[sort])
        inside = np.flatnonzero(winding)
        if len(inside) == 0:
            return
        at, after = sort[inside], sort[inside + 1]
        start = crossings.first[at]
        length = crossings.first[after] - start
        total = int(length.sum())
        if total:
            run_start = np.cumsum(length) - length
            cells = np.repeat(crossings.row[at] * self.padded[1] + start - run_start, length) + np.arange(total)
            np.maximum.at(rank.reshape(-1), cells, np.repeat(road_rank[road[at]], length))

    def grow(self) -> NDArray[np.uint16]:
        """``near`` from ``rank``: per coarse cell the rank of the nearest road within the steps (0: none that near).

        After t steps a cell holds the widest road within t steps; that never decreases with t, so the
        value at the first step that reaches the cell (the widest of the nearest roads) is the
        smallest nonzero one over the steps: the minimum once 0 has become the largest value.
        """
        grown = self._grown
        _block_reduce(self.rank, self.factor, np.maximum, self._strip, grown[0])  # the widest road of each block
        for step in range(self._steps):
            cv2.dilate(
                grown[step], self._kernels[step % 2], dst=grown[step + 1], borderType=cv2.BORDER_CONSTANT, borderValue=0
            )
        np.subtract(grown, 1, out=grown)  # no road (0) wraps round to the largest value
        np.min(grown, axis=0, out=self.near)
        np.add(self.near, 1, out=self.near)  # and back to 0
        return self.near


def _block_reduce(a: np.ndarray, k: int, op: np.ufunc, strip: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``op`` over each k × k block of ``a`` (both sides whole blocks) into ``out``: k − 1 whole-array steps over
    the rows into ``strip``, then over the columns (a reduction over the short block axes costs several times more)."""
    by_rows = a.reshape(-1, k, a.shape[1])
    np.copyto(strip, by_rows[:, 0])
    for i in range(1, k):
        op(strip, by_rows[:, i], out=strip)
    by_cols = strip.reshape(strip.shape[0], -1, k)
    np.copyto(out, by_cols[:, :, 0])
    for i in range(1, k):
        op(out, by_cols[:, :, i], out=out)
    return out
