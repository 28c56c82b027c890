"""The map's field of view: the tile's road area rasterised into the BEV grid at a pose.

A cell is road when its centre lies inside the union of the road polygons. The
raster is an exact scanline fill on cell centres (nonzero winding over all rings
at once, holes oriented against their exteriors), so a road edge moves with the
pose continuously and the filled area matches the true area to a fraction of a
cell along each edge. ``cv2.fillPoly`` is not used: it fills every cell an edge
touches, which widens each road by about one cell, and it fills overlapping
polygons even-odd.

Two steps, so the localization search can reuse the first for many poses:
:func:`road_rings` flattens polygons into edge arrays once (local metres);
:meth:`FovRasterizer.rasterize_rings` rasterises them at a pose with numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from ..geo import GeoPose
from ..map.tile import MapTile
from ..map.tile_cache import RecentTiles
from .bev import BevGrid

_POLYGON = int(shapely.GeometryType.POLYGON)


@dataclass(frozen=True)
class RoadRings:
    """Polygon boundaries as directed edges in local metres, holes oriented against exteriors.

    ``start``/``end`` are (E, 2); walking every edge start→end keeps road on one
    side, so a winding count is nonzero exactly inside the union of the polygons,
    and the edges of one polygon alone (``road``: the polygon each edge belongs
    to, an index into the polygons given) count inside that polygon.
    """

    start: np.ndarray
    end: np.ndarray
    road: np.ndarray

    def __len__(self) -> int:
        return len(self.start)


@dataclass(frozen=True)
class Crossings:
    """Where edges cross the rows of cell centres: in ``row``, cells from ``first`` on are right of the
    crossing (``first`` in [0, cols]); ``weight`` is +1 or -1 by the edge's direction; ``edge`` indexes the rings."""

    row: np.ndarray
    first: np.ndarray
    weight: np.ndarray
    edge: np.ndarray


def road_rings(polygons: np.ndarray) -> RoadRings:
    """Edges of (multi)polygons, vectorised over all rings (no per-vertex Python work)."""
    parts, road = shapely.get_parts(np.asarray(polygons, dtype=object), return_index=True)
    is_polygon = shapely.get_type_id(parts) == _POLYGON
    parts, road = parts[is_polygon], road[is_polygon]
    if len(parts) == 0:
        empty = np.zeros((0, 2))
        return RoadRings(empty, empty, np.zeros(0, dtype=np.int64))
    rings, owner = shapely.get_rings(parts, return_index=True)
    # get_rings lists each polygon's exterior first, then its holes.
    ring_is_exterior = np.ones(len(rings), dtype=bool)
    ring_is_exterior[1:] = owner[1:] != owner[:-1]
    coords, ring_index = shapely.get_coordinates(rings, return_index=True)
    same = ring_index[1:] == ring_index[:-1]
    start, end = coords[:-1][same], coords[1:][same]
    edge_ring = ring_index[:-1][same]
    # Shoelace per ring: positive = counter-clockwise in (x east, y north).
    cross = start[:, 0] * end[:, 1] - end[:, 0] * start[:, 1]
    area2 = np.bincount(edge_ring, weights=cross, minlength=len(rings))
    flip = (area2 > 0) != ring_is_exterior  # exteriors CCW, holes CW
    edge_flip = flip[edge_ring]
    start, end = np.where(edge_flip[:, None], end, start), np.where(edge_flip[:, None], start, end)
    return RoadRings(np.ascontiguousarray(start), np.ascontiguousarray(end), road[owner[edge_ring]])


@dataclass(frozen=True)
class _FlatTile:
    """A tile's roads flattened once: their edges, where each road's are, and their bounding boxes."""

    tile: MapTile
    rings: RoadRings
    #: road_rings lists the edges road by road: road i's are first[i]:first[i] + count[i].
    first: np.ndarray
    count: np.ndarray
    #: Per road (min x, min y, −max x, −max y): a box meets the road's when all four are at most
    #: (max x, max y, −min x, −min y) of the box.
    bounds: np.ndarray

    @classmethod
    def of(cls, tile: MapTile) -> _FlatTile:
        rings = road_rings(tile.polygons)
        first = np.searchsorted(rings.road, np.arange(len(tile) + 1))
        bounds = shapely.bounds(tile.polygons).T if len(tile) else np.zeros((4, 0))
        signed = np.ascontiguousarray(bounds * np.array([1.0, 1.0, -1.0, -1.0])[:, None])
        return cls(tile, rings, first[:-1], np.diff(first), signed)


class TileRings:
    """The rings of a tile's roads, flattened once (a tile does not change), and those of any of its roads.

    Holds the last ``keep`` tiles it was asked about (as many as a node holds: a replay's frames go back and
    forth between the cells of the map's grid); one thread at a time, as the rasters that use it.
    """

    def __init__(self, keep: int = 8) -> None:
        self._held: RecentTiles[_FlatTile] = RecentTiles(keep)

    def _flat(self, tile: MapTile) -> _FlatTile:
        return self._held.find_or_add(lambda item: item.tile is tile, lambda: _FlatTile.of(tile))

    def in_box(self, tile: MapTile, x_min: float, y_min: float, x_max: float, y_max: float) -> np.ndarray:
        """The roads of ``tile`` whose bounding boxes meet the box (local metres), sorted."""
        query = np.array([[x_max], [y_max], [-x_min], [-y_min]])
        return np.flatnonzero((self._flat(tile).bounds <= query).all(axis=0))

    def of(self, tile: MapTile, roads: np.ndarray) -> RoadRings:
        """What ``road_rings(tile.polygons[roads])`` gives when ``roads`` (indices into the tile) are sorted:
        their edges in tile order, ``road`` the position in ``roads``."""
        flat = self._flat(tile)
        start, count = flat.first[roads], flat.count[roads]
        total = int(count.sum())
        run = np.cumsum(count) - count
        edge = np.repeat(start - run, count) + np.arange(total)
        rings = flat.rings
        return RoadRings(rings.start[edge], rings.end[edge], np.repeat(np.arange(len(roads)), count))


def grid_footprint(grid: BevGrid, x: float, y: float, yaw: float) -> shapely.Polygon:
    """``grid``'s outline in local metres for a vehicle at (x, y) with ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    corners = grid.corners()
    local = np.stack([x + c * corners[:, 0] - s * corners[:, 1], y + s * corners[:, 0] + c * corners[:, 1]], axis=1)
    return shapely.Polygon(local)


def scanline_crossings(
    grid: BevGrid, rings: RoadRings, x: float, y: float, yaw: float, margin: int = 0
) -> Crossings | None:
    """The crossings of ``rings`` with the rows of ``grid``'s cell centres for a vehicle at (x, y, yaw)
    in local metres (rows are half-open: an edge crosses rows lo ≤ r < hi); None when no edge crosses a row.

    With ``margin`` the rows and columns reach that many cells beyond the grid on every side, and
    ``row``/``first`` index that larger grid; its crossings inside the grid are the very numbers
    those of ``margin`` 0 are (the same arithmetic, shifted by a whole number of cells afterwards),
    so one set serves the map raster and a raster around it.
    """
    return stacked_crossings(grid, rings, ((x, y, yaw),), margin)


def stacked_crossings(
    grid: BevGrid, rings: RoadRings, poses: Sequence[tuple[float, float, float]], margin: int = 0
) -> Crossings | None:
    """:func:`scanline_crossings` at several poses (x, y, yaw) in one pass, as if their grids (grown by
    ``margin``) were stacked in the order given: pose i's rows come after i·(rows + 2·margin) rows, and
    ``edge`` indexes the rings as in a pose's own call. Each pose's numbers are those of its own call (the
    same arithmetic edge by edge; only numpy's cost a call is shared: the dense search's headings)."""
    rows, cols = grid.shape
    if len(rings) == 0:
        return None
    inv = 1.0 / grid.cell
    ends = []
    for x, y, yaw in poses:
        # local → vehicle → grid (col, row): one affine map for both edge ends.
        c, s = math.cos(yaw), math.sin(yaw)
        a = np.array([[s * inv, -c * inv], [-c * inv, -s * inv]])  # rows: d col, d row per (dx, dy)
        b = np.array(
            [grid.half_width * inv - 0.5 - (s * x - c * y) * inv, grid.x_max * inv - 0.5 + (c * x + s * y) * inv]
        )
        ends.append((rings.start @ a.T + b, rings.end @ a.T + b))
    p0, p1 = ends[0] if len(ends) == 1 else (np.concatenate([e[0] for e in ends]), np.concatenate([e[1] for e in ends]))
    r0, r1 = p0[:, 1], p1[:, 1]
    lo = _clip(np.ceil(np.minimum(r0, r1)), -margin, rows + margin).astype(np.int64)
    count = _clip(np.ceil(np.maximum(r0, r1)), -margin, rows + margin).astype(np.int64) - lo
    kept = np.flatnonzero(count > 0)
    if len(kept) == 0:
        return None
    # Per kept edge what each of its crossings needs, then one gather per quantity (``run``: a crossing's edge).
    count, r0k = count[kept], r0[kept]
    dr, c0, dc = r1[kept] - r0k, p0[kept, 0], p1[kept, 0] - p0[kept, 0]
    run = np.repeat(np.arange(len(kept)), count)
    row = np.arange(run.size) + np.repeat(lo[kept] - (np.cumsum(count) - count), count)
    t = (row - r0k[run]) / dr[run]
    col_x = c0[run] + t * dc[run]
    first = _clip(np.ceil(col_x), -margin, cols + margin).astype(np.int64)  # first cell centre right of it
    weight = np.where(dr > 0, 1, -1).astype(np.int16)[run]
    edge = kept[run]
    if len(ends) > 1:
        pose, edge = np.divmod(edge, len(rings))
        row += pose * (rows + 2 * margin)
    if margin:
        row, first = row + margin, first + margin
    return Crossings(row, first, weight, edge)


def _clip(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip`` in place on a temporary, without its Python wrapper (a third of its time on these small arrays)."""
    np.maximum(a, lo, out=a)
    np.minimum(a, hi, out=a)
    return a


class FovRasterizer:
    """Rasterises map road area into a :class:`~mapval_ros.validation.bev.BevGrid` at a vehicle pose.

    The pose is the vehicle frame's origin (on the ground below the rear axle) in the
    tile's local frame with its ENU yaw; grid x is the heading, grid y its left.
    """

    def __init__(self, grid: BevGrid) -> None:
        self.grid = grid
        #: The rings of the tiles it rasterises (an attributor of the same tiles can share them).
        self.tile_rings = TileRings()
        self._corners = [(float(a), float(b)) for a, b in grid.corners()]
        # The last tile and pose :meth:`rasterize_local` filled, and a copy of its raster.
        self._last: tuple[MapTile, float, float, float] | None = None
        self._last_road = np.empty(grid.shape, dtype=bool)

    def footprint(self, x: float, y: float, yaw: float) -> shapely.Polygon:
        """The grid's outline in local metres for a vehicle at (x, y) with ``yaw``."""
        return grid_footprint(self.grid, x, y, yaw)

    def rasterize(self, tile: MapTile, pose: GeoPose, out: np.ndarray | None = None) -> np.ndarray:
        """Map road cells (bool, ``grid.shape``) for a vehicle at ``pose`` on ``tile``."""
        px, py = tile.frame.point_to_local(pose.lat, pose.lon)
        return self.rasterize_local(tile, px, py, pose.yaw, out)

    def rasterize_local(
        self, tile: MapTile, x: float, y: float, yaw: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        """As :meth:`rasterize` with the pose in the tile's local metres. The same tile and pose as the last call give a
        copy of its raster, not a second fill: a study frame's dice at its corrected pose, then its validation there."""
        last = self._last
        if last is not None and last[0] is tile and last[1:] == (x, y, yaw):
            out = np.empty(self.grid.shape, dtype=bool) if out is None else out
            np.copyto(out, self._last_road)
            return out
        road = self.rasterize_rings(self.rings_near(tile, x, y, yaw), x, y, yaw, out)
        np.copyto(self._last_road, road)
        self._last = (tile, x, y, yaw)
        return road

    def rings_near(self, tile: MapTile, x: float, y: float, yaw: float) -> RoadRings:
        """The rings of the roads whose bounding boxes meet the grid's at the pose (``road`` indexes the tile).

        A road that holds no cell centre adds nothing to any cell's winding (each of its rings
        crosses a row of the grid as often one way as the other, all beside the cells), so the
        bounding-box candidates fill the very cells the roads that intersect the grid do, and the
        tile's rings are flattened once for all its frames instead of per frame.
        """
        c, s = math.cos(yaw), math.sin(yaw)
        cx = [x + c * forward - s * left for forward, left in self._corners]
        cy = [y + s * forward + c * left for forward, left in self._corners]
        return self.tile_rings.of(tile, self.tile_rings.in_box(tile, min(cx), min(cy), max(cx), max(cy)))

    def rasterize_rings(
        self, rings: RoadRings, x: float, y: float, yaw: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Scanline fill of ``rings`` at a pose: cell centres with nonzero winding are road."""
        return self.rasterize_crossings(scanline_crossings(self.grid, rings, x, y, yaw), out)

    def rasterize_crossings(
        self, crossings: Crossings | None, out: np.ndarray | None = None, margin: int = 0
    ) -> np.ndarray:
        """The fill of crossings (:func:`scanline_crossings`, of the grid grown by ``margin`` cells)."""
        rows, cols = self.grid.shape
        if out is None:
            out = np.empty(self.grid.shape, dtype=bool)
        if crossings is None:
            out[:] = False
            return out
        row, first, weight = crossings.row, crossings.first, crossings.weight
        if margin:
            keep = (row >= margin) & (row < rows + margin)
            row, first, weight = row[keep] - margin, np.clip(first[keep] - margin, 0, cols), weight[keep]
        if len(row) == 0:
            out[:] = False
            return out
        out[...] = _fill(row, first, weight, rows, cols).reshape(rows, cols)
        return out

    def rasterize_poses(self, rings: RoadRings, poses: Sequence[tuple[float, float, float]]) -> np.ndarray:
        """:meth:`rasterize_rings` at several poses (x, y, yaw) at once: pose i's raster at [i] of a new array."""
        rows, cols = self.grid.shape
        crossings = stacked_crossings(self.grid, rings, poses)
        if crossings is None:
            return np.zeros((len(poses), rows, cols), dtype=bool)
        return _fill(crossings.row, crossings.first, crossings.weight, len(poses) * rows, cols).reshape(-1, rows, cols)


def _fill(row: np.ndarray, first: np.ndarray, weight: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """The fill of crossings (at least one, ``first`` in [0, cols]) of a grid of ``rows`` × ``cols``, flat.

    The cells row-major from each crossing on, to the next, share one winding number: the running sum of
    the weights in that order (every row's crossings sum to zero, so a row's winding starts at zero; a
    crossing right of the grid, at the next row's first cell, sorts with that row's and adds zero to it).
    """
    at = row * cols + first
    order = np.argsort(at, kind="stable")
    at = at[order]
    n = len(at)
    inside = np.empty(n + 1, dtype=bool)  # before the first crossing: outside
    inside[0] = False
    np.not_equal(np.cumsum(weight[order]), 0, out=inside[1:])
    lengths = np.empty(n + 1, dtype=np.int64)  # of the runs between crossings, and before and after them
    lengths[0], lengths[n] = at[0], rows * cols - at[-1]
    np.subtract(at[1:], at[:-1], out=lengths[1:n])
    return np.repeat(inside, lengths)
