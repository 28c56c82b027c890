"""Errors named by their road: each false-negative and false-positive cell of a frame given to a map road.

An alarm says how much road the segmentation missed or invented; the next
question is where. A false negative is map road the segmentation did not see,
so its cell lies on the map: it goes to the road whose area holds the cell
centre. A false positive is road where the map has none: it goes to the nearest
map road when that is within ``max_distance_m`` (road bleeding over a kerb, a
junction drawn too wide), else to *off-map* (road invented in a car park or a
field). Roads are the tile's: an OSM way (pieces of one way add up) or a
Lanelet2 lanelet, with the id, name and class the tile keeps.

Per frame, one road raster (:mod:`~mapval_ros.validation.road_raster`) filled
from the crossings of the roads near the view with the rows of cell centres;
the same crossings give the map raster, so a validator asking for attribution
fills roads once, not twice. Where road areas overlap (a junction, lanelets that
cross) the cell goes to the widest road (the first listed of equally wide ones).
The raster reaches ``max_distance_m`` beyond the BEV grid on every side, so a
false positive at the edge of the view still finds a road just outside it;
false positives find their road on its coarse copy in cells of about
:data:`NEAR_CELL_M`, counted per coarse cell rather than one by one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..geo import GeoPose
from ..map.tile import MapTile
from .bev import BevGrid
from .fov import Crossings, FovRasterizer, RoadRings, TileRings, grid_footprint, scanline_crossings
from .road_raster import RoadRaster

#: How far (m) from a map road a false positive still counts as that road's.
NEAR_ROAD_M = 4.0
#: Cell size (m) of the raster the nearest road of a false positive is looked up in.
NEAR_CELL_M = 0.8
OFF_MAP = "off-map"
#: Roads the raster tells apart (its cells are uint16 ranks, 0 = no road).
_MAX_ROADS = 65535


@dataclass(frozen=True)
class RoadError:
    """False-positive and false-negative area (m²) of one map road in one frame; ``way_id`` None is off-map.

    ``fp_at``/``fn_at`` are the mean grid (row, column) of the road's FP/FN cells (None without any):
    where an overlay writes the road's name.
    """

    way_id: int | None
    name: str
    highway: str
    fp_m2: float
    fn_m2: float
    fp_at: tuple[float, float] | None = field(default=None, compare=False)
    fn_at: tuple[float, float] | None = field(default=None, compare=False)

    @property
    def off_map(self) -> bool:
        return self.way_id is None

    @property
    def total_m2(self) -> float:
        return self.fp_m2 + self.fn_m2

    @property
    def label(self) -> str:
        """How a message names the road: "Wilhelminenstraße (way 4312)", "way 4312", or "off-map"."""
        if self.way_id is None:
            return OFF_MAP
        return f"{self.name} (way {self.way_id})" if self.name else f"way {self.way_id}"

    def place(self, area_m2: float) -> str:
        """Where an error of ``area_m2`` is, for a sentence: "on Wilhelminenstraße (way 4312, 21 m²)",
        "on way 4312 (21 m²)", "off the map (34 m²)"."""
        area = f"{area_m2:.0f} m²" if area_m2 >= 10 else f"{area_m2:.1f} m²"
        if self.way_id is None:
            return f"off the map ({area})"
        return f"on {self.name} (way {self.way_id}, {area})" if self.name else f"on way {self.way_id} ({area})"


@dataclass(frozen=True)
class Attribution:
    """A frame's error areas by road: every road with FP or FN cells (and off-map FP), most error first."""

    roads: tuple[RoadError, ...]

    @classmethod
    def empty(cls) -> Attribution:
        return cls(())

    def top_fn(self, n: int = 3) -> list[RoadError]:
        """The ``n`` roads with the most false-negative area (off-map has none), largest first."""
        return sorted((r for r in self.roads if r.fn_m2 > 0), key=_by("fn_m2"))[:n]

    def top_fp(self, n: int = 3) -> list[RoadError]:
        """The ``n`` roads (off-map among them) with the most false-positive area, largest first."""
        return sorted((r for r in self.roads if r.fp_m2 > 0), key=_by("fp_m2"))[:n]

    @property
    def worst_fn(self) -> RoadError | None:
        top = self.top_fn(1)
        return top[0] if top else None

    @property
    def worst_fp(self) -> RoadError | None:
        top = self.top_fp(1)
        return top[0] if top else None

    @property
    def worst(self) -> RoadError | None:
        """The road (or off-map) with the most FP and FN area together."""
        return self.roads[0] if self.roads else None


def _by(field: str) -> Callable[[RoadError], tuple[float, bool, int]]:
    """Sort key: that area descending, then way id (off-map last among equals) for a stable order."""
    return lambda r: (-getattr(r, field), r.way_id is None, r.way_id or 0)


@dataclass(frozen=True)
class RoadsAround:
    """The roads near one pose (in local metres): tile indices ``roads``, their edges with ``rings.road`` into
    ``roads``, the edges' crossings with the rows of the attributor's road raster, and ``by_width``: positions in
    ``roads`` from the lowest overlap priority to the highest (the road of rank r is ``roads[by_width[r - 1]]``)."""

    x: float
    y: float
    yaw: float
    roads: np.ndarray
    rings: RoadRings
    crossings: Crossings | None
    by_width: np.ndarray


class RoadAttributor:
    """Gives the error cells of frames on one :class:`~mapval_ros.validation.bev.BevGrid` to the roads of a tile.

    Keeps scratch rasters between calls, so one attributor serves one thread at a time.
    """

    def __init__(self, grid: BevGrid, max_distance_m: float = NEAR_ROAD_M) -> None:
        if not (math.isfinite(max_distance_m) and max_distance_m >= 0):
            raise ValueError(f"max_distance_m must be finite and non-negative, got {max_distance_m}")
        self.grid = grid
        self.max_distance_m = float(max_distance_m)
        k = max(1, int(round(NEAR_CELL_M / grid.cell)))
        #: BEV cells the road raster reaches beyond the grid on each side (whole coarse cells).
        self.margin = k * int(math.ceil(max_distance_m / (k * grid.cell)))
        m = self.margin * grid.cell
        self.outer = BevGrid(grid.x_min - m, grid.x_max + m, grid.half_width + m, grid.cell)
        self._raster = RoadRaster(grid, self.margin, k, self.max_distance_m)
        self._map = FovRasterizer(grid)  # the map raster where roads' windings could cancel
        self._rings = TileRings()
        self._filled: tuple[RoadsAround, bool] | None = None
        # Grid cell (flat) → its cell in the padded road raster, and in the coarse raster (for positions).
        row, col = np.divmod(np.arange(grid.rows * grid.cols), grid.cols)
        padded_cols = self._raster.padded[1]
        self._outer_of = ((row + self.margin) * padded_cols + col + self.margin).astype(np.int32)
        self._coarse_of = (((row + self.margin) // k) * (padded_cols // k) + (col + self.margin) // k).astype(np.int32)
        self._widths: tuple[MapTile, np.ndarray] | None = None

    def around(self, tile: MapTile, x: float, y: float, yaw: float) -> RoadsAround:
        """The roads of ``tile`` within reach of the grid for a vehicle at (x, y, yaw) in local metres.

        They give the map raster too (:meth:`map_road`: roads beyond the grid add nothing to it),
        so a validator looks the roads up once.
        """
        roads = tile.query(grid_footprint(self.outer, x, y, yaw))
        if len(roads) > _MAX_ROADS:
            raise ValueError(
                f"{len(roads)} map roads around the view: more than the {_MAX_ROADS} the road raster holds"
            )
        rings = self._rings.of(tile, roads)
        crossings = scanline_crossings(self.grid, rings, x, y, yaw, self.margin)
        # Ranks by width, and among equally wide roads the one listed first in the tile ranks higher.
        by_width = np.lexsort((-roads, self._road_widths(tile)[roads]))
        return RoadsAround(x, y, yaw, roads, rings, crossings, by_width)

    def map_road(self, around: RoadsAround, out: np.ndarray | None = None) -> np.ndarray:
        """The map raster (bool, grid shape) at ``around``'s pose: the cells
        :meth:`~mapval_ros.validation.fov.FovRasterizer.rasterize_rings` gives for its rings, from the road
        raster that then serves :meth:`attribute_around` too."""
        if self._fill(around):
            return np.not_equal(self._raster.rank[self._raster.inner], 0, out=out)
        return self._map.rasterize_crossings(around.crossings, out, self.margin)

    def attribute(
        self, tile: MapTile, pose: GeoPose, fp: np.ndarray, fn: np.ndarray, positions: bool = False
    ) -> Attribution:
        """The roads of ``tile`` that the FP and FN cells (bool, grid shape) of a frame at ``pose`` belong to;
        with ``positions`` also where each road's error cells are (``RoadError.fp_at``/``fn_at``, for an overlay)."""
        x, y = (float(v) for v in tile.to_local(pose.lat, pose.lon))
        return self.attribute_around(tile, self.around(tile, x, y, pose.yaw), fp, fn, positions)

    def attribute_around(
        self, tile: MapTile, around: RoadsAround, fp: np.ndarray, fn: np.ndarray, positions: bool = False
    ) -> Attribution:
        """As :meth:`attribute`, with the roads around the pose already looked up (:meth:`around`)."""
        if fp.shape != self.grid.shape or fn.shape != self.grid.shape:
            raise ValueError(
                f"FP and FN masks must have the grid's shape {self.grid.shape}, got {fp.shape}, {fn.shape}"
            )
        if not (fp.any() or fn.any()):
            return Attribution.empty()
        self._fill(around)
        raster, n = self._raster, len(around.roads)
        # Per rank (0: none) FP cells, their row and column sums, and the same for FN.
        stats = np.zeros((6, n + 1))
        if positions:
            fp_cells, fn_cells = np.flatnonzero(fp), np.flatnonzero(fn)
            fn_road = raster.rank.reshape(-1)[self._outer_of[fn_cells]]
            missing = fn_road == 0
            if len(fp_cells) or missing.any():
                near = raster.grow().reshape(-1)
                fn_road[missing] = near[self._coarse_of[fn_cells[missing]]]
                _per_road(stats[:3], fp_cells, near[self._coarse_of[fp_cells]], self.grid.cols)
            _per_road(stats[3:], fn_cells, fn_road, self.grid.cols)
        else:  # counts per coarse cell, not cell by cell
            stats[3] = np.bincount(raster.rank[raster.inner][fn], minlength=n + 1)
            lost = bool(stats[3, 0])  # map cells the raster put just outside every road (a rounding at an edge)
            if lost or fp.any():
                near = raster.grow()
                stats[0] = np.bincount(
                    near[raster.inner_blocks].reshape(-1), raster.block_counts(fp).reshape(-1), n + 1
                )
                if lost:
                    cells = np.flatnonzero(fn & (raster.rank[raster.inner] == 0))
                    stats[3, 0] = 0
                    stats[3] += np.bincount(near.reshape(-1)[self._coarse_of[cells]], minlength=n + 1)
        return self._summary(tile, around.roads[around.by_width], stats, positions)

    def _fill(self, around: RoadsAround) -> bool:
        """The road raster for ``around`` (filled once per ``around``); True when its roads' windings cannot cancel."""
        if self._filled is None or self._filled[0] is not around:
            rank_of = np.empty(len(around.roads), dtype=np.uint16)
            rank_of[around.by_width] = np.arange(1, len(around.roads) + 1)
            self._filled = (around, self._raster.fill(around.crossings, around.rings.road, rank_of))
        return self._filled[1]

    def _road_widths(self, tile: MapTile) -> np.ndarray:
        """Carriageway width per road of the tile (0 for areas, which have no centreline): the overlap priority."""
        if self._widths is None or self._widths[0] is not tile:
            widths = np.zeros(len(tile))
            widths[tile.segments.road] = tile.segments.width
            self._widths = (tile, widths)
        return self._widths[1]

    def _summary(self, tile: MapTile, order: np.ndarray, stats: np.ndarray, positions: bool) -> Attribution:
        """Per-rank ``stats`` (rank 0: off-map) summed per way into :class:`RoadError` s, most error first."""
        per_rank = stats.T.tolist()
        ways: dict[int, tuple[int, list[float]]] = {}  # way id → its first road, its six sums
        for rank in (np.flatnonzero(stats[0, 1:] + stats[3, 1:]) + 1).tolist():
            road = int(order[rank - 1])
            way = int(tile.way_ids[road])
            if way in ways:
                ways[way] = (ways[way][0], [a + b for a, b in zip(ways[way][1], per_rank[rank], strict=True)])
            else:
                ways[way] = (road, per_rank[rank])
        area = self.grid.cell_area
        out = [
            RoadError(way, str(tile.names[road]), str(tile.highway[road]), *_areas(sums, area, positions))
            for way, (road, sums) in ways.items()
        ]
        if per_rank[0][0]:  # off the map: FP only (FN there is map road no road was found for)
            out.append(RoadError(None, "", "", *_areas([*per_rank[0][:3], 0.0, 0.0, 0.0], area, positions)))
        out.sort(key=lambda r: (-r.total_m2, r.way_id is None, r.way_id or 0))
        return Attribution(tuple(out))


def _per_road(stats: np.ndarray, cells: np.ndarray, rank: np.ndarray, cols: int) -> None:
    """Into ``stats`` (3, ranks): per rank the number of ``cells`` (flat grid indices) and their row and column sums."""
    row, col = np.divmod(cells, cols)
    n = stats.shape[1]
    stats[0], stats[1], stats[2] = (np.bincount(rank, w, n) for w in (None, row, col))


def _areas(
    sums: list[float], area: float, positions: bool
) -> tuple[float, float, tuple[float, float] | None, tuple[float, float] | None]:
    """FP and FN m² from (FP cells, rows, columns, FN cells, rows, columns), with their mean cells when asked."""
    fp, fp_row, fp_col, fn, fn_row, fn_col = sums
    fp_at = (fp_row / fp, fp_col / fp) if positions and fp else None
    fn_at = (fn_row / fn, fn_col / fn) if positions and fn else None
    return fp * area, fn * area, fp_at, fn_at
