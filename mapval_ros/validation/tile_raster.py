"""A tile's roads for naming errors, rasterised once in the tile's frame and cut out at a pose by affine warps.

What the attribution needs per cell (the widest road holding its centre; on a coarse copy, the
nearest road within reach: :mod:`~mapval_ros.validation.road_raster`) was rasterised per frame from
the polygons around the view, and grown cell by cell for the nearest road. A tile does not change,
so both are rasterised once, in the tile's own local frame (x east, y north) at the BEV grid's cell
size, and a frame reads them with one ``cv2.warpAffine`` each: the tile cell nearest each grid cell
centre. The tile's cells are filled as the map raster fills grid cells (nonzero winding on cell
centres, :func:`~mapval_ros.validation.fov.scanline_crossings`), so a grid cell's road differs
from the exact raster's only where a road edge passes between its centre and the nearest tile cell
centre (within √2/2 of a cell of the edge); the map raster itself, which the metrics count, stays
the exact one (:class:`~mapval_ros.validation.fov.FovRasterizer`), and a map cell whose tile cell
holds no road is given the nearest road, as a false positive is.

The tile is filled in blocks of about :data:`BLOCK` × :data:`BLOCK` cells, anchored on the local
origin, when a view first reaches them: a frame costs a block fill only where the drive is new,
and memory grows with the ground driven, not with the tile (unfilled cells are never touched).
"""

from __future__ import annotations

import math
import mmap
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from ..map.tile import MapTile
from ..map.tile_cache import RecentTiles
from .bev import BevGrid
from .fov import TileRings, scanline_crossings
from .road_raster import RoadRaster

#: Cells on a side of a block of the tile raster, about (rounded up to whole coarse cells).
BLOCK = 256
#: Tile raster cells on a side at most (``cv2.warpAffine`` indexes its source with 16-bit coordinates).
MAX_CELLS = 32_000
#: Blocks added beyond a view that reaches past the raster, on the side it does.
SLACK = 2
#: Roads a tile raster tells apart (its cells are uint16 ranks, 0 = no road).
MAX_ROADS = 65535


class TileRaster:
    """The roads of one tile at ``cell`` metres: ``rank`` (the widest road holding a cell's centre, 0 none;
    ``order[rank - 1]`` is its index in the tile) and ``near`` (cells of ``factor`` × ``factor``: the rank of the
    nearest road within ``max_distance_m``).

    Row 0 is the north edge, column 0 the west edge; the arrays grow (by whole blocks) to hold every view asked for.
    """

    def __init__(self, tile: MapTile, cell: float, factor: int, max_distance_m: float, rings: TileRings) -> None:
        if len(tile) > MAX_ROADS:
            raise ValueError(f"{len(tile)} map roads in the tile: more than the {MAX_ROADS} the road raster holds")
        self.tile, self.cell, self.factor = tile, float(cell), factor
        self.block = factor * -(-BLOCK // factor)
        self.span = self.block * self.cell
        #: How far a view's outline is grown to find its blocks (a grid cell centre's nearest tile cell lies in the
        #: outline grown by one cell).
        self.pad = 2 * self.cell
        margin = factor * int(math.ceil(max_distance_m / (factor * cell) - 1e-9))
        # One block as a grid seen from a vehicle at its south edge's middle heading north: row 0 north, column 0 west.
        self._roads = RoadRaster(BevGrid(0.0, self.span, 0.5 * self.span, self.cell), margin, factor, max_distance_m)
        self._reach = margin * self.cell
        self._rings = rings
        widths = np.zeros(len(tile))
        widths[tile.segments.road] = tile.segments.width
        #: Tile indices from the lowest overlap priority to the highest: by width, the first listed of equals higher.
        self.order = np.lexsort((-np.arange(len(tile)), widths))
        self._rank_of = np.empty(len(tile), dtype=np.uint16)
        self._rank_of[self.order] = np.arange(1, len(tile) + 1)
        #: The north-west block: its column (west edge) and row (north edge), in blocks from the local origin.
        self.first = (0, 0)
        #: Per block (row, column) its cells' ranks: a block's cells together, so a filled block touches its own
        #: memory only (row after row of the whole raster, it would touch a page of every row it crosses).
        self.rank = np.zeros((0, 0, self.block, self.block), dtype=np.uint16)
        self.near = np.zeros((0, 0), dtype=np.uint16)
        #: Which blocks are filled.
        self.filled = np.zeros((0, 0), dtype=bool)
        # Room for the tile's circle from the start (untouched zeros cost no memory), so views on it never copy
        # (a tile too large for that grows as views reach out).
        (cx, cy), r = tile.center_xy, tile.radius_m
        west, east, north, south = self._blocks(cx - r, cx + r, cy - r, cy + r)
        if max(east - west + 1, north - south + 1) * self.block <= MAX_CELLS:
            self._grow(west, east, north, south)

    def _blocks(self, x_min: float, x_max: float, y_min: float, y_max: float) -> tuple[int, int, int, int]:
        """The block columns (west, east) and rows (north, south: by north edge) that the box reaches."""
        pad, span = self.pad, self.span
        west, east = math.floor((x_min - pad) / span), math.floor((x_max + pad) / span)
        north, south = math.ceil((y_max + pad) / span), math.ceil((y_min - pad) / span)
        return west, east, north, south

    def ensure(self, xs: list[float], ys: list[float]) -> None:
        """Fill every block that the convex polygon with corners (``xs``, ``ys``) in order (local metres) reaches,
        growing the arrays to hold its box. A view turned off the axes covers about a tenth less of its box's blocks
        than the box does: those are left unfilled (it reads no cell of them)."""
        west, east, north, south = self._blocks(min(xs), max(xs), min(ys), max(ys))
        rows, cols = self.filled.shape
        first_col, first_row = self.first
        if not (cols and first_col <= west and east < first_col + cols and north <= first_row < south + rows):
            self._grow(west, east, north, south)
        c0, r0 = west - self.first[0], self.first[1] - north
        blocks = self.filled[r0 : r0 + north - south + 1, c0 : c0 + east - west + 1]
        if not blocks.all():
            for r, c in np.argwhere(~blocks).tolist():
                if self._reaches(r0 + r, c0 + c, xs, ys):
                    self._fill(r0 + r, c0 + c)

    def _reaches(self, r: int, c: int, xs: list[float], ys: list[float]) -> bool:
        """Whether the convex polygon meets block (row r, column c) grown by :attr:`pad`: the box test passed, so by
        the separating axis theorem only the polygon's edge normals can part them."""
        west, south = self._block_corner(r, c)
        west, south, size = west - self.pad, south - self.pad, self.span + 2 * self.pad
        corners = ((west, south), (west + size, south), (west, south + size), (west + size, south + size))
        for i in range(len(xs)):
            nx, ny = ys[i] - ys[i - 1], xs[i - 1] - xs[i]  # the normal of the edge from corner i − 1 to corner i
            polygon = [nx * x + ny * y for x, y in zip(xs, ys, strict=True)]
            block = [nx * x + ny * y for x, y in corners]
            if max(block) < min(polygon) or min(block) > max(polygon):
                return False
        return True

    def _block_corner(self, r: int, c: int) -> tuple[float, float]:
        """The south-west corner (local metres) of block (row r, column c) of the arrays."""
        return (self.first[0] + c) * self.span, (self.first[1] - r - 1) * self.span

    def _grow(self, bx0: int, bx1: int, by0: int, by1: int) -> None:
        """The arrays grown to hold the block columns bx0..bx1 (west to east) and rows by0..by1 (by north edge,
        north to south), the blocks filled so far kept."""
        rows, cols = self.filled.shape
        if cols:  # a side that grows gets room for more views beyond it too (if it fits): a copy is rare
            x0, x1, y0, y1 = self.first[0], self.first[0] + cols - 1, self.first[1], self.first[1] - rows + 1
            for slack in (SLACK, 0):
                w, e = (x0 if bx0 >= x0 else bx0 - slack), (x1 if bx1 <= x1 else bx1 + slack)
                n, s = (y0 if by0 <= y0 else by0 + slack), (y1 if by1 >= y1 else by1 - slack)
                if max(n - s + 1, e - w + 1) * self.block <= MAX_CELLS:
                    break
            bx0, bx1, by0, by1 = w, e, n, s
        shape = (by0 - by1 + 1, bx1 - bx0 + 1)
        if max(shape) * self.block > MAX_CELLS:
            raise ValueError(
                f"a view {max(shape) * self.span:.0f} m from the rest of the tile's raster: "
                f"more than the {MAX_CELLS} cells a side it holds (is the pose on this tile?)"
            )
        at = (by0 - self.first[1] if cols else 0, self.first[0] - bx0 if cols else 0)  # old blocks in the new
        # Only the filled blocks are copied: untouched zeros stay untouched (and cost no memory).
        old = (self.filled, self.rank, self.near)
        self.filled = np.zeros(shape, dtype=bool)
        self.rank = _untouched_zeros((*shape, self.block, self.block))
        k = self.block // self.factor  # coarse cells a block
        self.near = np.zeros((shape[0] * k, shape[1] * k), dtype=np.uint16)
        for r, c in np.argwhere(old[0]).tolist():
            self.filled[at[0] + r, at[1] + c] = True
            self.rank[at[0] + r, at[1] + c] = old[1][r, c]
            self.near[(at[0] + r) * k : (at[0] + r + 1) * k, (at[1] + c) * k : (at[1] + c + 1) * k] = old[2][
                r * k : (r + 1) * k, c * k : (c + 1) * k
            ]
        self.first = (bx0, by0)

    def _fill(self, r: int, c: int) -> None:
        """Block (row r, column c) of the arrays: its cells from the crossings of the roads within reach of it."""
        west, south = self._block_corner(r, c)
        x, reach = west + 0.5 * self.span, self._reach
        east, north = west + self.span, south + self.span
        roads = self._rings.in_box(self.tile, west - reach, south - reach, east + reach, north + reach)
        rings = self._rings.of(self.tile, roads)
        crossings = scanline_crossings(self._roads.grid, rings, x, south, math.pi / 2, self._roads.margin)
        self._roads.fill(crossings, rings.road, self._rank_of[roads])
        self.rank[r, c] = self._roads.rank[self._roads.inner]
        n = self.block // self.factor
        self.near[r * n : (r + 1) * n, c * n : (c + 1) * n] = self._roads.grow()[self._roads.inner_blocks]
        self.filled[r, c] = True


@dataclass(frozen=True)
class TileView:
    """A grid at one pose on a :class:`TileRaster`: ``to_rank`` and ``to_near`` map grid (column, row) to the cells
    of those arrays (2 × 3 affine matrices, ``cv2.warpAffine``'s inverse map)."""

    raster: TileRaster
    grid: BevGrid
    to_rank: NDArray[np.float64]
    to_near: NDArray[np.float64]

    def near(self) -> NDArray[np.uint16]:
        """Per grid cell the rank of the nearest road within reach, on the coarse copy (0: none that near)."""
        rows, cols = self.grid.shape
        near = cv2.warpAffine(
            self.raster.near,
            self.to_near,
            (cols, rows),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        return cast(NDArray[np.uint16], near)

    def ranks_at(self, cells: np.ndarray) -> NDArray[np.uint16]:
        """For grid cells (flat indices) the rank of the widest road holding their tile cells' centres (0: none);
        looked up cell by cell, as the cells asked about (the false negatives) are usually a few of the grid's."""
        row, col = np.divmod(cells, self.grid.cols)
        (a, b, c), (d, e, f) = self.to_rank.tolist()
        tile_col = np.floor(a * col + b * row + (c + 0.5)).astype(np.intp)
        tile_row = np.floor(d * col + e * row + (f + 0.5)).astype(np.intp)
        rank, size = self.raster.rank, self.raster.block
        blocks_down, blocks_across = rank.shape[:2]
        inside = (tile_col >= 0) & (tile_col < blocks_across * size) & (tile_row >= 0) & (tile_row < blocks_down * size)
        block_row, cell_row = np.divmod(tile_row[inside], size)
        block_col, cell_col = np.divmod(tile_col[inside], size)
        out = np.zeros(len(cells), dtype=np.uint16)  # one flat gather: a third less than indexing the four axes
        out[inside] = rank.reshape(-1)[((block_row * blocks_across + block_col) * size + cell_row) * size + cell_col]
        return out


def _untouched_zeros(shape: tuple[int, ...]) -> NDArray[np.uint16]:
    """uint16 zeros in pages of their own that the system maps only when written (an anonymous mapping): the
    allocator may hand ``np.zeros`` memory it has to clear, and so touch, whole."""
    size = math.prod(shape) * 2
    return np.frombuffer(mmap.mmap(-1, max(size, 1)), dtype=np.uint16, count=size // 2).reshape(shape)


class TileRasters:
    """The :class:`TileRaster` of the last ``keep`` tiles a grid is asked about (as many as a node holds); one
    thread at a time. Bounded by count, not by the tiles' lifetime: a raster holds its tile, so a cache keyed
    weakly by the tile would never let either go (a node driving on grew by a tile's raster every cell). The rasters
    are filled from ``rings`` (a validator's map raster's: a tile's rings flattened once for both)."""

    def __init__(self, grid: BevGrid, factor: int, max_distance_m: float, rings: TileRings, keep: int = 8) -> None:
        self.grid, self.factor, self.max_distance_m, self.rings = grid, factor, max_distance_m, rings
        self._corners = [(float(a), float(b)) for a, b in grid.corners()]
        self._rasters: RecentTiles[TileRaster] = RecentTiles(keep)

    def raster(self, tile: MapTile) -> TileRaster:
        """The tile's raster, made (empty) on first asking."""
        return self._rasters.find_or_add(
            lambda held: held.tile is tile,
            lambda: TileRaster(tile, self.grid.cell, self.factor, self.max_distance_m, self.rings),
        )

    def view(self, tile: MapTile, x: float, y: float, yaw: float) -> TileView:
        """The grid for a vehicle at (x, y) with ENU ``yaw`` in the tile's local metres, its blocks filled."""
        raster = self.raster(tile)
        g, cell = self.grid, self.grid.cell
        c, s = math.cos(yaw), math.sin(yaw)
        xs = [x + c * forward - s * left for forward, left in self._corners]
        ys = [y + s * forward + c * left for forward, left in self._corners]
        raster.ensure(xs, ys)
        # Grid cell (column j, row i) has its centre at vehicle (x_max − (i + ½)·cell, half_width − (j + ½)·cell);
        # local (X, Y) is in tile cell ((X − west) / cell − ½, (north − Y) / cell − ½).
        west, north = raster.first[0] * raster.span, raster.first[1] * raster.span
        fx, fy = g.x_max - 0.5 * cell, g.half_width - 0.5 * cell
        col0 = (x + c * fx - s * fy - west) / cell - 0.5
        row0 = (north - y - s * fx - c * fy) / cell - 0.5
        to_rank = np.array([[s, -c, col0], [c, s, row0]])
        # Tile cell (col, row) is in coarse cell ((col + ½) / k − ½, (row + ½) / k − ½).
        to_near = to_rank / self.factor
        to_near[:, 2] += 0.5 / self.factor - 0.5
        return TileView(raster, g, to_rank, to_near)
