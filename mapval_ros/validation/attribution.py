"""Errors named by their road: each false-negative and false-positive cell of a frame given to a map road.

An alarm says how much road the segmentation missed or invented; the next
question is where. A false negative is map road the segmentation did not see,
so its cell lies on the map: it goes to the road whose area holds the cell
centre. A false positive is road where the map has none: it goes to the nearest
map road when that is within ``max_distance_m`` (road bleeding over a kerb, a
junction drawn too wide), else to *off-map* (road invented in a car park or a
field). Roads are the tile's: an OSM way (pieces of one way add up) or a
Lanelet2 lanelet, with the id, name and class the tile keeps.

Per frame, only when the frame has error cells:

- a road raster: every road polygon near the view scan-filled on its own, with
  the crossings of the map raster's exact fill (:mod:`mapval_ros.validation.fov`), so a
  cell is in a road exactly when its centre is, as in the map raster. Where road
  areas overlap (a junction, lanelets that cross) the cell goes to the widest
  road (the first listed of equally wide ones): the carriageway a side street's
  mouth runs into belongs to the main road.
  The raster reaches ``max_distance_m`` beyond the BEV grid on every side, so a
  false positive at the edge of the view still finds a road just outside it.
- false positives: the nearest road on a copy of the raster in cells of about
  :data:`NEAR_CELL_M` (a cell of the copy belongs to the widest road in it), the
  roads grown outward cell by cell up to ``max_distance_m`` (alternating 4- and
  8-neighbour steps: distances within 8 % of Euclidean). A distance transform
  with labels (``cv2.distanceTransformWithLabels``) on the BEV cells would cost
  more than the rest of the validation, and several times the growth on the
  copy; there, the nearest road and the distance limit are right to about one
  coarse cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..geo import GeoPose
from ..map.tile import MapTile
from .bev import BevGrid
from .fov import RoadRings, grid_footprint, road_rings, scanline_crossings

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


def _by(field: str):
    """Sort key: that area descending, then way id (off-map last among equals) for a stable order."""
    return lambda r: (-getattr(r, field), r.way_id is None, r.way_id or 0)


@dataclass(frozen=True)
class RoadsAround:
    """The roads near one pose (in local metres): tile indices, and their edges with ``rings.road`` into ``roads``."""

    x: float
    y: float
    yaw: float
    roads: np.ndarray
    rings: RoadRings


class RoadAttributor:
    """Gives the error cells of frames on one :class:`~mapval_ros.validation.bev.BevGrid` to the roads of a tile.

    Keeps scratch rasters between calls, so one attributor serves one thread at a time.
    """

    def __init__(self, grid: BevGrid, max_distance_m: float = NEAR_ROAD_M) -> None:
        if not (math.isfinite(max_distance_m) and max_distance_m >= 0):
            raise ValueError(f"max_distance_m must be finite and non-negative, got {max_distance_m}")
        self.grid = grid
        self.max_distance_m = float(max_distance_m)
        self.factor = max(1, int(round(NEAR_CELL_M / grid.cell)))
        coarse_cell = self.factor * grid.cell
        #: BEV cells the road raster reaches beyond the grid on each side (whole coarse cells).
        self.margin = self.factor * int(math.ceil(max_distance_m / coarse_cell))
        m = self.margin * grid.cell
        self.outer = BevGrid(grid.x_min - m, grid.x_max + m, grid.half_width + m, grid.cell)
        rows, cols = self.outer.shape
        k = self.factor
        self._padded = (-(-rows // k) * k, -(-cols // k) * k)
        self._rank = np.zeros(self._padded, dtype=np.uint16)
        self._blocks = np.empty(self._padded, dtype=np.uint16)
        self._block = np.ones((k, k), dtype=np.uint8)
        self._coarse_shape = (self._padded[0] // k, self._padded[1] // k)
        self._grown = np.empty(self._coarse_shape, dtype=np.uint16)
        self._front = np.empty(self._coarse_shape, dtype=np.uint16)
        #: Growth steps to reach max_distance_m, alternately 4- and 8-neighbour (an octagon, within 8 % of a circle).
        self._steps = int(math.ceil(max_distance_m / coarse_cell - 1e-9))
        self._kernels = (cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)), np.ones((3, 3), dtype=np.uint8))
        # Grid cell (flat) → its cell in the padded road raster, and in the coarse raster.
        row, col = np.divmod(np.arange(grid.rows * grid.cols), grid.cols)
        self._outer_of = ((row + self.margin) * self._padded[1] + col + self.margin).astype(np.int32)
        coarse_cols = self._padded[1] // k
        self._coarse_of = (((row + self.margin) // k) * coarse_cols + (col + self.margin) // k).astype(np.int32)
        self._widths: tuple[MapTile, np.ndarray] | None = None

    def around(self, tile: MapTile, x: float, y: float, yaw: float) -> RoadsAround:
        """The roads of ``tile`` within reach of the grid for a vehicle at (x, y, yaw) in local metres.

        Their rings give the map raster too (:meth:`~mapval_ros.validation.fov.FovRasterizer.rasterize_rings`:
        roads beyond the grid add nothing to it), so a validator looks the roads up once.
        """
        roads = tile.query(grid_footprint(self.outer, x, y, yaw))
        if len(roads) > _MAX_ROADS:
            raise ValueError(
                f"{len(roads)} map roads around the view: more than the {_MAX_ROADS} the road raster holds"
            )
        return RoadsAround(x, y, yaw, roads, road_rings(tile.polygons[roads]))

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
        fp_cells, fn_cells = np.flatnonzero(fp), np.flatnonzero(fn)
        if len(fp_cells) == 0 and len(fn_cells) == 0:
            return Attribution.empty()
        roads = around.roads
        # Ranks by width, and among equally wide roads the one listed first in the tile ranks higher.
        by_width = np.lexsort((-roads, self._road_widths(tile)[roads]))
        order = roads[by_width]  # the road of rank r is order[r - 1]
        rank = self._paint(around, by_width)
        fn_road = rank.reshape(-1)[self._outer_of[fn_cells]].astype(np.int64) - 1
        missing = fn_road < 0  # a map cell the raster put just outside every road (a rounding at an edge)
        if len(fp_cells) or missing.any():
            near = self._near(rank).reshape(-1)
            fp_road = near[self._coarse_of[fp_cells]].astype(np.int64) - 1
            fn_road[missing] = near[self._coarse_of[fn_cells[missing]]].astype(np.int64) - 1
        else:
            fp_road = fn_road[:0]
        return self._summary(tile, order, fp_cells, fp_road, fn_cells, fn_road, positions)

    def _road_widths(self, tile: MapTile) -> np.ndarray:
        """Carriageway width per road of the tile (0 for areas, which have no centreline): the overlap priority."""
        if self._widths is None or self._widths[0] is not tile:
            widths = np.zeros(len(tile))
            widths[tile.segments.road] = tile.segments.width
            self._widths = (tile, widths)
        return self._widths[1]

    def _paint(self, around: RoadsAround, by_width: np.ndarray) -> np.ndarray:
        """The road raster: per cell 0 (no road) or the rank of its widest road (``roads[by_width]`` are ranks
        1, 2, ...)."""
        rank = self._rank
        rank.fill(0)
        crossings = scanline_crossings(self.outer, around.rings, around.x, around.y, around.yaw)
        if crossings is None:
            return rank
        rank_of = np.empty(len(around.roads), dtype=np.uint16)
        rank_of[by_width] = np.arange(1, len(around.roads) + 1)
        road = around.rings.road[crossings.edge]
        # Each road's crossings in one row, left to right: its winding number is the running sum
        # (every row of a closed ring sums to zero), and the cells between a crossing where the
        # winding becomes nonzero and the next crossing are inside that road.
        sort = np.lexsort((crossings.first, crossings.row, road))
        first, row, road = crossings.first[sort], crossings.row[sort], road[sort]
        inside = np.flatnonzero(np.cumsum(crossings.weight[sort]) != 0)
        start, length = first[inside], first[inside + 1] - first[inside]
        total = int(length.sum())
        if total == 0:
            return rank
        run_start = np.cumsum(length) - length
        cells = np.repeat(row[inside] * self._padded[1] + start - run_start, length) + np.arange(total)
        np.maximum.at(rank.reshape(-1), cells, np.repeat(rank_of[road[inside]], length))
        return rank

    def _near(self, rank: np.ndarray) -> np.ndarray:
        """The coarse raster of the nearest road's rank within ``max_distance_m`` (0: none that near).

        A coarse cell starts with the widest road among its fine cells; then the roads grow
        outward one coarse cell per step, each cell taking the first road to reach it (the
        widest where several arrive at once), so after the steps every cell holds the nearest
        road within reach.
        """
        k = self.factor
        # The widest road of each k × k block: a dilation anchored at the block's corner, read at the corners.
        cv2.dilate(rank, self._block, dst=self._blocks, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        grown, front = self._grown, self._front
        np.copyto(grown, self._blocks[::k, ::k])
        for step in range(self._steps):
            cv2.dilate(grown, self._kernels[step % 2], dst=front, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            cv2.copyTo(front, cv2.compare(grown, 0, cv2.CMP_EQ), grown)
        return grown

    def _summary(
        self,
        tile: MapTile,
        order: np.ndarray,
        fp_cells: np.ndarray,
        fp_road: np.ndarray,
        fn_cells: np.ndarray,
        fn_road: np.ndarray,
        positions: bool,
    ) -> Attribution:
        """Cell counts (and mean positions) per road (``-1`` = off-map) summed per way into :class:`RoadError` s."""
        n, cols = len(order), self.grid.cols
        fp = _per_road(fp_cells, fp_road, n, cols, positions)
        fn = _per_road(fn_cells, fn_road, n, cols, positions)
        ways: dict[int, list] = {}  # way id → [its first road, FP cells, row sum, column sum, FN the same]
        for k, road in enumerate(order.tolist(), start=1):
            if fp[0][k] or fn[0][k]:
                way = ways.setdefault(int(tile.way_ids[road]), [road, 0, 0, 0, 0, 0, 0])
                for j, column in enumerate((*fp, *fn), start=1):
                    way[j] += column[k]
        area = self.grid.cell_area
        out = [
            RoadError(
                way,
                str(tile.names[road]),
                str(tile.highway[road]),
                p * area,
                q * area,
                _mean(p, p_row, p_col) if positions else None,
                _mean(q, q_row, q_col) if positions else None,
            )
            for way, (road, p, p_row, p_col, q, q_row, q_col) in ways.items()
        ]
        if fp[0][0]:
            out.append(
                RoadError(
                    None, "", "", fp[0][0] * area, 0.0, _mean(fp[0][0], fp[1][0], fp[2][0]) if positions else None
                )
            )
        out.sort(key=lambda r: (-r.total_m2, r.way_id is None, r.way_id or 0))
        return Attribution(tuple(out))


def _per_road(cells: np.ndarray, road: np.ndarray, n: int, cols: int, positions: bool) -> tuple[list, list, list]:
    """Per road rank (index 0: off-map) the number of ``cells`` and, with ``positions``, their row and column sums."""
    count = np.bincount(road + 1, minlength=n + 1).tolist()
    if not positions:
        return count, count, count  # placeholders the caller does not read
    row, col = np.divmod(cells, cols)
    return count, np.bincount(road + 1, row, n + 1).tolist(), np.bincount(road + 1, col, n + 1).tolist()


def _mean(cells: float, row_sum: float, col_sum: float) -> tuple[float, float] | None:
    return (row_sum / cells, col_sum / cells) if cells else None
