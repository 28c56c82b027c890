"""Errors named by their road: each false-negative and false-positive cell of a frame given to a map road.

An alarm says how much road the segmentation missed or invented; the next
question is where. A false negative is map road the segmentation did not see,
so its cell lies on the map: it goes to the road whose area holds the cell
centre. A false positive is road where the map has none: it goes to the nearest
map road when that is within ``max_distance_m`` (road bleeding over a kerb, a
junction drawn too wide), else to *off-map* (road invented in a car park or a
field). Roads are the tile's: an OSM way (pieces of one way add up) or a
Lanelet2 lanelet, with the id, name and class the tile keeps.

Per tile, one road raster (:mod:`~mapval_ros.validation.tile_raster`): per cell
the widest road holding its centre, and on a coarse copy in cells of about
:data:`NEAR_CELL_M` the nearest road within ``max_distance_m``; per frame both
are cut out at the pose (two affine warps) and the error cells counted per road
(a bincount each). Where road areas overlap (a junction, lanelets that cross)
the cell goes to the widest road (the first listed of equally wide ones). The
nearest road is looked up over the tile, not the view, so a false positive at
the edge of the view still finds a road just outside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..geo import GeoPose
from ..map.tile import MapTile
from .bev import BevGrid
from .fov import TileRings
from .tile_raster import TileRasters, TileView

#: How far (m) from a map road a false positive still counts as that road's.
NEAR_ROAD_M = 4.0
#: Cell size (m) of the raster the nearest road of a false positive is looked up in.
NEAR_CELL_M = 0.8
OFF_MAP = "off-map"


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

    @cached_property
    def worst_fn(self) -> RoadError | None:
        """``top_fn(1)``'s road (None without any): one pass, once (a frame's status and alarms both ask)."""
        return min((r for r in self.roads if r.fn_m2 > 0), key=_by("fn_m2"), default=None)

    @cached_property
    def worst_fp(self) -> RoadError | None:
        """``top_fp(1)``'s road (None without any), as :attr:`worst_fn`."""
        return min((r for r in self.roads if r.fp_m2 > 0), key=_by("fp_m2"), default=None)

    @property
    def worst(self) -> RoadError | None:
        """The road (or off-map) with the most FP and FN area together."""
        return self.roads[0] if self.roads else None


def _by(field: str) -> Callable[[RoadError], tuple[float, bool, int]]:
    """Sort key: that area descending, then way id (off-map last among equals) for a stable order."""
    return lambda r: (-getattr(r, field), r.way_id is None, r.way_id or 0)


class RoadAttributor:
    """Gives the error cells of frames on one :class:`~mapval_ros.validation.bev.BevGrid` to the roads of a tile.

    Through each tile's raster (:mod:`~mapval_ros.validation.tile_raster`), filled from the tile's rings
    (``rings``: a validator passes its map raster's, so a tile's rings are flattened once for both). Keeps the
    rasters of the tiles it is asked about (as long as the tiles live), so one attributor serves one
    thread at a time.
    """

    def __init__(self, grid: BevGrid, max_distance_m: float = NEAR_ROAD_M, rings: TileRings | None = None) -> None:
        if not (math.isfinite(max_distance_m) and max_distance_m >= 0):
            raise ValueError(f"max_distance_m must be finite and non-negative, got {max_distance_m}")
        self.grid = grid
        self.max_distance_m = float(max_distance_m)
        factor = max(1, int(round(NEAR_CELL_M / grid.cell)))
        self.rasters = TileRasters(grid, factor, self.max_distance_m, rings or TileRings())

    def view(self, tile: MapTile, x: float, y: float, yaw: float) -> TileView:
        """The grid on ``tile``'s raster for a vehicle at (x, y, yaw) in local metres: its map raster
        (:meth:`TileView.map_road`) and the roads :meth:`attribute_view` names."""
        return self.rasters.view(tile, x, y, yaw)

    def attribute(
        self, tile: MapTile, pose: GeoPose, fp: np.ndarray, fn: np.ndarray, positions: bool = False
    ) -> Attribution:
        """The roads of ``tile`` that the FP and FN cells (bool, grid shape) of a frame at ``pose`` belong to;
        with ``positions`` also where each road's error cells are (``RoadError.fp_at``/``fn_at``, for an overlay)."""
        x, y = tile.frame.point_to_local(pose.lat, pose.lon)
        return self.attribute_view(self.view(tile, x, y, pose.yaw), fp, fn, positions)

    def attribute_view(self, view: TileView, fp: np.ndarray, fn: np.ndarray, positions: bool = False) -> Attribution:
        """As :meth:`attribute`, with the view of the pose already cut (:meth:`view`)."""
        if fp.shape != self.grid.shape or fn.shape != self.grid.shape:
            raise ValueError(
                f"FP and FN masks must have the grid's shape {self.grid.shape}, got {fp.shape}, {fn.shape}"
            )
        if not (fp.any() or fn.any()):
            return Attribution.empty()
        n = len(view.raster.tile)
        fn_cells = np.flatnonzero(fn)
        fn_rank = view.ranks_at(fn_cells)
        missing = fn_rank == 0  # map cells that the tile raster puts just outside every road (within a cell of it)
        fp_rank = np.zeros(0, dtype=np.uint16)
        if missing.any() or fp.any():
            near = view.near()
            fn_rank[missing] = near.reshape(-1)[fn_cells[missing]]
            fp_rank = near[fp]
        # Per rank (0: none) FP cells, their row and column sums, and the same for FN.
        stats = np.zeros((6, n + 1))
        if positions:
            _per_road(stats[:3], np.flatnonzero(fp), fp_rank, self.grid.cols)
            _per_road(stats[3:], fn_cells, fn_rank, self.grid.cols)
        else:
            stats[0] = np.bincount(fp_rank, minlength=n + 1)
            stats[3] = np.bincount(fn_rank, minlength=n + 1)
        return self._summary(view.raster.tile, view.raster.order, stats, positions)

    def _summary(self, tile: MapTile, order: np.ndarray, stats: np.ndarray, positions: bool) -> Attribution:
        """Per-rank ``stats`` (rank 0: off-map) summed per way into :class:`RoadError` s, most error first."""
        ranks = np.flatnonzero(stats[0, 1:] + stats[3, 1:]) + 1
        ways: dict[int, tuple[int, list[float]]] = {}  # way id → its first road, its six sums
        for rank, sums in zip(ranks.tolist(), stats[:, ranks].T.tolist(), strict=True):
            road = int(order[rank - 1])
            way = int(tile.way_ids[road])
            if way in ways:
                ways[way] = (ways[way][0], [a + b for a, b in zip(ways[way][1], sums, strict=True)])
            else:
                ways[way] = (road, sums)
        area = self.grid.cell_area
        out = [
            RoadError(way, str(tile.names[road]), str(tile.highway[road]), *_areas(sums, area, positions))
            for way, (road, sums) in ways.items()
        ]
        if stats[0, 0]:  # off the map: FP only (FN there is map road no road was found for)
            out.append(RoadError(None, "", "", *_areas([*stats[:3, 0].tolist(), 0.0, 0.0, 0.0], area, positions)))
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
