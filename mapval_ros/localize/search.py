"""What both searches share: the search area around a GPS fix, the reference masks, the confidence.

The search radius bounds the GPS error the correction can undo. The default,
15 m, is 3σ of a Cityscapes-like fix (σ ≈ 5 m, paper Sec. IV-A: dice 0.50 ± 0.28 at
the GPS pose) and still small enough that a parallel street (typically 40 m or
more away in a town) stays out of reach; docs/localization.md gives the measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from ..geo import GeoPose
from ..map.tile import MapTile
from ..validation.fov import FovRasterizer, RoadRings
from ..validation.metrics import BevFrame
from .options import DEFAULT_RADIUS_M as DEFAULT_RADIUS_M  # where study/config.py and the searches read it
from .result import EMPTY_SEGMENTATION, NO_ROAD_IN_RADIUS, TILE_TOO_SMALL, LocalizationResult

#: A rival position must be at least this far from the best to count against it in the confidence.
NEIGHBOURHOOD_M = 1.0
#: Half width of the band along (or across) the road in which the directional rivals are sought.
BAND_M = 0.5
#: A road counts as the one driven on when its direction is within this of the heading.
ALIGNED_DEG = 30.0


@dataclass(frozen=True)
class SearchArea:
    """The GPS pose in the tile's local metres, the road rings in reach and the segments in the radius."""

    tile: MapTile
    gps: GeoPose
    x: float
    y: float
    yaw: float
    radius: float
    rings: RoadRings
    segments: np.ndarray

    def pose(self, x: float, y: float, yaw: float) -> GeoPose:
        if (x, y, yaw) == (self.x, self.y, self.yaw):
            return self.gps
        lat, lon = self.tile.frame.to_geodetic(x, y)
        return GeoPose(float(lat), float(lon), wrap(yaw))


def search_area(tile: MapTile, gps: GeoPose, radius: float, rasterizer: FovRasterizer) -> SearchArea | str:
    """The area to search, or the reason there is none (a :mod:`~mapval_ros.localize.result` reason).

    The rings are the rasterizer's flattened tile's (:class:`~mapval_ros.validation.fov.TileRings`: the very
    edges ``road_rings`` gives for the roads in reach), which its raster at the corrected pose uses too.
    """
    grid = rasterizer.grid
    reach = grid.reach_m
    x, y = tile.frame.point_to_local(gps.lat, gps.lon)
    if not tile.covers_local(x, y, radius + reach):
        return TILE_TOO_SMALL
    near = tile.segments_near(x, y, radius)
    if len(near) == 0:
        return NO_ROAD_IN_RADIUS
    roads = tile.query(shapely.Point(x, y).buffer(radius + reach + grid.cell))
    return SearchArea(tile, gps, x, y, gps.yaw, radius, rasterizer.tile_rings.of(tile, roads), near)


def precheck(
    frame: BevFrame, rasterizer: FovRasterizer, tile: MapTile, gps: GeoPose, radius: float, method: str
) -> SearchArea | LocalizationResult:
    """The search area, or the uncorrected result saying why there is nothing to search.

    The uncorrected result has the dice at the GPS pose where the tile reaches that far.
    """
    reason = EMPTY_SEGMENTATION if frame.road_cells == 0 else ""
    area = search_area(tile, gps, radius, rasterizer)
    if isinstance(area, SearchArea) and not reason:
        return area
    if isinstance(area, str):
        reason = reason or area
    dice = math.nan
    if tile.covers(gps.lat, gps.lon, rasterizer.grid.reach_m):
        dice = frame.dice(rasterizer.rasterize(tile, gps))
    return LocalizationResult.not_corrected(method, gps, reason, dice)


def wrap(angle: float) -> float:
    """An angle in radians wrapped to [−π, π]."""
    return math.remainder(float(angle), 2.0 * math.pi)


def road_yaw_near(area: SearchArea, x: float, y: float, yaw: float) -> float:
    """Yaw of the road the vehicle at (x, y, yaw) is on, of its two directions the one closer to ``yaw``.

    The nearest segment within :data:`ALIGNED_DEG` of the heading (at a junction the
    crossing street may be nearer), else the nearest segment.
    """
    segments = area.tile.segments
    distance = segments.distance_to(x, y)
    misalignment = np.abs(np.remainder(segments.yaw - yaw + 0.5 * np.pi, np.pi) - 0.5 * np.pi)
    aligned = misalignment <= math.radians(ALIGNED_DEG)
    nearest = int(np.argmin(np.where(aligned, distance, np.inf))) if aligned.any() else int(np.argmin(distance))
    road = float(segments.yaw[nearest])
    return road if abs(wrap(road - yaw)) <= math.pi / 2 else wrap(road + math.pi)


def along_across(
    dx: NDArray[np.float64] | float, dy: NDArray[np.float64] | float, road_yaw: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A world displacement split into along the road (forward) and across it (to its left), metres."""
    c, s = math.cos(road_yaw), math.sin(road_yaw)
    return c * np.asarray(dx) + s * np.asarray(dy), -s * np.asarray(dx) + c * np.asarray(dy)


def confidence(
    xy: np.ndarray, score: np.ndarray, road_yaw: float, chosen: int | None = None
) -> tuple[float, float, float]:
    """Dice margins (overall, along, across) between the chosen candidate (default: the best) and its best rival.

    A rival lies at least :data:`NEIGHBOURHOOD_M` from the chosen position; along
    the road, it also lies within :data:`BAND_M` of the road line through it
    (across: of the perpendicular). NaN where no candidate qualifies (e.g. a road
    narrower than the neighbourhood has no rival across it); negative where a
    rival scores higher.
    """
    best = int(np.argmax(score)) if chosen is None else int(chosen)
    along, across = along_across(xy[:, 0] - xy[best, 0], xy[:, 1] - xy[best, 1], road_yaw)
    far = np.hypot(along, across) >= NEIGHBOURHOOD_M
    top = float(score[best])

    def margin(mask: np.ndarray) -> float:
        return top - float(score[mask].max()) if mask.any() else math.nan

    return (margin(far), margin(far & (np.abs(across) <= BAND_M)), margin(far & (np.abs(along) <= BAND_M)))


def finish(
    area: SearchArea,
    frame: BevFrame,
    rasterizer: FovRasterizer,
    method: str,
    x: float,
    y: float,
    yaw: float,
    dice_before: float,
    margins: tuple[float, float, float],
    candidates: int,
    road_yaw: float,
) -> LocalizationResult:
    """The corrected result at local pose (x, y, yaw), with shifts split along/across the road there (``road_yaw``:
    :func:`road_yaw_near` the pose, which the dense search's confidence has too).

    The dice after is the validator's at the pose as reported (latitude/longitude), not the search's score at
    (x, y): a cell centre exactly on a road edge can tip either way in the round trip.
    """
    pose = area.pose(x, y, yaw)
    dice_after = frame.dice(rasterizer.rasterize(area.tile, pose))
    along, across = along_across(x - area.x, y - area.y, road_yaw)
    return LocalizationResult(
        corrected=True,
        reason="",
        method=method,
        gps=area.gps,
        pose=pose,
        shift_m=math.hypot(x - area.x, y - area.y),
        shift_along_m=float(along),
        shift_across_m=float(across),
        heading_change_deg=math.degrees(wrap(yaw - area.yaw)),
        dice_before=dice_before,
        dice_after=dice_after,
        confidence=margins[0],
        confidence_along=margins[1],
        confidence_across=margins[2],
        road_yaw=road_yaw,
        candidates=candidates,
    )


def dice_at(
    frame: BevFrame,
    rasterizer: FovRasterizer,
    area: SearchArea,
    x: float,
    y: float,
    yaw: float,
    out: np.ndarray | None = None,
) -> float:
    """The validator's dice (:meth:`BevFrame.dice`) with the map rasterised at local pose (x, y, yaw)."""
    return frame.dice(rasterizer.rasterize_rings(area.rings, x, y, yaw, out))
