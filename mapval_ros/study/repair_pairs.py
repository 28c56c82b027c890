"""Which (cell, segment) pairs the repair measures: all frames' cells at once, in tiles, the segments culled per tile.

The profiles (:mod:`.repair_measure`) and the added roads (:mod:`.repair_added`)
ask of each ground-truth cell which mapped segment is nearest and whether one
lies within some distance. Asked frame by frame of every cell against every
segment near the frame, it took more CPU a frame than the frame's own passes:
a few thousand cells and a few segments a frame, so mostly the cost of the
calls. So the frames' cells are measured together (:class:`Batch`), and only
the pairs that can matter: each frame's cells are cut into square tiles of
:data:`TILE_M` in the vehicle frame, once (at any pose a tile's cells stay within
its radius of its centre), and a segment is paired with a tile's cells only
where it can come within the distance asked of one of them: the distance from
the tile's centre less the tile's radius is the nearest any of its cells can be.
Every pair left out is farther than asked from its cell, so the per-cell answers
are those of all the pairs, exactly (the callers say why for theirs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TILE_M = 1.6
#: Added to every culling distance: the cells' and the tiles' distances are rounded differently (by ~1e-12 m).
SLACK_M = 1e-3


def ranges(first: NDArray[np.int64], count: NDArray[np.int64]) -> NDArray[np.int64]:
    """``first[g], first[g] + 1, …, first[g] + count[g] − 1`` for every group ``g``, concatenated: the items of
    ragged groups (a frame's segments, a tile's pairs) gathered without a loop over the groups."""
    start = np.cumsum(count) - count
    index: NDArray[np.int64] = np.repeat(first - start, count) + np.arange(int(np.sum(count)))
    return index


@dataclass(frozen=True)
class Tiles:
    """One frame's cells by tile: ``order`` sorts them by tile, ``tile`` is each sorted cell's tile; per tile its
    centre (vehicle frame) and radius (its farthest cell from the centre)."""

    order: NDArray[np.int64]
    tile: NDArray[np.int64]
    centre: NDArray[np.float64]
    radius: NDArray[np.float64]

    @classmethod
    def of(cls, cells: NDArray[np.float64]) -> Tiles:
        if len(cells) == 0:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
        # Column by column: a row gather or an axis reduction of an (n, 2) array costs several times two of a column.
        x, y = np.ascontiguousarray(cells[:, 0]), np.ascontiguousarray(cells[:, 1])
        kx, ky = np.floor(x / TILE_M).astype(np.int64), np.floor(y / TILE_M).astype(np.int64)
        low_x, low_y = kx.min(), ky.min()
        number = (kx - low_x) * (int(ky.max() - low_y) + 1) + ky - low_y
        # A stable sort is one order whatever the type; numpy's for 16 bits is a radix sort (a frame has ~500 tiles).
        order = np.argsort(number.astype(np.uint16) if number.max() < 1 << 16 else number, kind="stable")
        sorted_number = number[order]
        new = np.concatenate([[True], sorted_number[1:] != sorted_number[:-1]])
        first = np.flatnonzero(new)
        at = order[first]
        centre = np.column_stack([(kx[at] + 0.5) * TILE_M, (ky[at] + 0.5) * TILE_M])
        tile = np.cumsum(new) - 1
        radius = np.maximum.reduceat(np.hypot(x[order] - centre[:, 0][tile], y[order] - centre[:, 1][tile]), first)
        return cls(order.astype(np.int64), tile.astype(np.int64), centre, radius)


def _rotated(
    x: NDArray[np.float64], y: NDArray[np.float64], count: NDArray[np.int64], poses: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points (vehicle frame, ``count`` a frame, frame after frame) in the drive frame at the frames' ``poses``:
    ``x + cos·u − sin·v``, ``y + sin·u + cos·v`` a point at a time, the bits a frame at a time gives."""
    c = np.repeat([math.cos(yaw) for yaw in poses[:, 2]], count)
    s = np.repeat([math.sin(yaw) for yaw in poses[:, 2]], count)
    px, py = np.repeat(poses[:, 0], count), np.repeat(poses[:, 1], count)
    return px + c * x - s * y, py + s * x + c * y


@dataclass(frozen=True)
class Batch:
    """Several frames' cells of one kind in one numbering: the cells (vehicle frame, frame after frame: ``x``,
    ``y``), how many a frame and each one's frame; the frames' tiles numbered together, how many a frame, each one's
    centre and radius; ``order`` sorts the cells by tile, ``tile`` is each sorted cell's tile; per tile its cells' count
    and the first of them in that order (``tile_cells``, ``tile_start``)."""

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    count: NDArray[np.int64]
    frame: NDArray[np.int64]
    order: NDArray[np.int64]
    tile: NDArray[np.int64]
    tile_count: NDArray[np.int64]
    centre: NDArray[np.float64]
    radius: NDArray[np.float64]
    tile_cells: NDArray[np.int64]
    tile_start: NDArray[np.int64]

    @classmethod
    def of(cls, cells: list[NDArray[np.float64]], tiles: list[Tiles]) -> Batch:
        count = np.array([len(c) for c in cells], dtype=np.int64)
        tile_count = np.array([len(t.radius) for t in tiles], dtype=np.int64)
        cell_first, tile_first = np.cumsum(count) - count, np.cumsum(tile_count) - tile_count
        xy = np.concatenate([*cells, np.zeros((0, 2))])
        tile = np.concatenate([t.tile + s for t, s in zip(tiles, tile_first, strict=True)] + [np.zeros(0, np.int64)])
        tile_cells = np.bincount(tile, minlength=int(tile_count.sum()))
        return cls(
            np.ascontiguousarray(xy[:, 0]),
            np.ascontiguousarray(xy[:, 1]),
            count,
            np.repeat(np.arange(len(cells)), count),
            np.concatenate([t.order + s for t, s in zip(tiles, cell_first, strict=True)] + [np.zeros(0, np.int64)]),
            tile,
            tile_count,
            np.concatenate([*(t.centre for t in tiles), np.zeros((0, 2))]),
            np.concatenate([*(t.radius for t in tiles), np.zeros(0)]),
            tile_cells,
            np.cumsum(tile_cells) - tile_cells,
        )

    def frames(self, a: int, b: int) -> Batch:
        """The batch of frames ``a`` to ``b`` − 1 alone, as :meth:`of` them gives it: slices of this one's arrays."""
        cells, tiles = np.cumsum(np.concatenate([[0], self.count])), np.cumsum(np.concatenate([[0], self.tile_count]))
        c0, c1, t0, t1 = int(cells[a]), int(cells[b]), int(tiles[a]), int(tiles[b])
        return Batch(
            self.x[c0:c1],
            self.y[c0:c1],
            self.count[a:b],
            self.frame[c0:c1] - a,
            self.order[c0:c1] - c0,
            self.tile[c0:c1] - t0,
            self.tile_count[a:b],
            self.centre[t0:t1],
            self.radius[t0:t1],
            self.tile_cells[t0:t1],
            self.tile_start[t0:t1] - c0,
        )

    def in_drive(self, poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every cell in the drive frame at its frame's pose (``poses``: frames × (x, y, yaw))."""
        return _rotated(self.x, self.y, self.count, poses)


@dataclass(frozen=True)
class Near:
    """Each tile against each segment near its frame: the pair's tile (ascending), segment (ascending within a
    tile), the nearest any of the tile's cells can be to it (m); tile ``t``'s pairs are ``bounds[t]:bounds[t+1]``."""

    tile: NDArray[np.int64]
    segment: NDArray[np.int64]
    nearest_m: NDArray[np.float64]
    bounds: NDArray[np.int64]


def near_tiles(
    batch: Batch,
    poses: NDArray[np.float64],
    near: NDArray[np.bool_],
    a: NDArray[np.float64],
    v: NDArray[np.float64],
) -> Near:
    """The tiles against the segments ``a`` + [0, 1] ``v`` (drive frame) ``near`` (frames × segments) their frame."""
    per_frame = near.sum(axis=1)
    frame_first = np.cumsum(per_frame) - per_frame
    segment_of_frame = np.nonzero(near)[1]
    tile_frame = np.repeat(np.arange(len(batch.tile_count)), batch.tile_count)
    count = per_frame[tile_frame]
    bounds = np.concatenate([[0], np.cumsum(count)]).astype(np.int64)
    tile = np.repeat(np.arange(len(count)), count)
    segment = segment_of_frame[ranges(frame_first[tile_frame], count)]
    cx, cy = _rotated(batch.centre[:, 0], batch.centre[:, 1], batch.tile_count, poses)
    # A column's gather, not the (n, 2) array's: two and a half times faster.
    dx, dy = cx[tile] - a[:, 0][segment], cy[tile] - a[:, 1][segment]
    vx, vy = v[:, 0][segment], v[:, 1][segment]
    t = np.clip((dx * vx + dy * vy) / np.maximum(vx * vx + vy * vy, 1e-12), 0.0, 1.0)
    nearest = np.hypot(dx - t * vx, dy - t * vy) - batch.radius[tile]
    return Near(tile.astype(np.int64), segment.astype(np.int64), nearest, bounds)


@dataclass(frozen=True)
class Pairs:
    """The pairs kept, grouped by cell: ``cells`` are the cells that have any (indices of the batch's cells: first
    the ``single`` cells that have one pair, then those that have more, each in tile order); pair ``i`` joins cell
    ``cell[i]`` (``cells[of[i]]``) and segment ``segment[i]`` (ascending within a cell); a cell's pairs start at
    ``start``, so the single cells' pairs are the first ``single``."""

    cells: NDArray[np.int64]
    of: NDArray[np.int64]
    cell: NDArray[np.int64]
    segment: NDArray[np.int64]
    start: NDArray[np.int64]
    single: int


def cell_pairs(batch: Batch, near: Near, kept: NDArray[np.bool_]) -> Pairs:
    """Every cell paired with the segments of its tile's pairs ``kept`` (one flag a pair of ``near``).

    A cell with one pair (most of them: a tile with one segment near it) needs no search for its nearest: those
    come first, so that the callers search only the rest, a slice.
    """
    index = np.flatnonzero(kept)
    per_tile = np.bincount(near.tile[index], minlength=len(batch.radius))
    # A tile's cells are one run in tile order and share its pairs: which cells have one pair and which more, and
    # where each one's pairs are, is said a tile at a time and repeated for its cells.
    one = np.flatnonzero(per_tile == 1)
    tiles = np.concatenate([one, np.flatnonzero(per_tile > 1)])
    n = batch.tile_cells[tiles]
    count = np.repeat(per_tile[tiles], n)
    start = np.cumsum(count) - count
    first = np.repeat((np.cumsum(per_tile) - per_tile)[tiles], n)
    of = np.repeat(np.arange(len(count)), count)
    segment = near.segment[index][np.repeat(first - start, count) + np.arange(len(of))]
    cells = batch.order[ranges(batch.tile_start[tiles], n)]
    single = int(n[: len(one)].sum())
    return Pairs(cells, of, np.repeat(cells, count), segment.astype(np.int64, copy=False), start, single)
