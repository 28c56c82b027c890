"""``MapTile``: the road area around a centre, in the tile's local metric frame.

Everything downstream (field-of-view raster, localization, the node) asks a
tile "which road area is here"; it never touches OSM files. Coordinates are the
tile's :class:`~mapval_ros.geo.LocalFrame` (x east, y north, metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely import STRtree

from ..geo import LocalFrame


@dataclass(frozen=True)
class RoadSegments:
    """Centreline segments of the roads: what the localization search walks along and across.

    ``start``/``end`` are (N, 2) local metres, ``width`` the carriageway width (m),
    ``road`` the index of the segment's road in the tile (into ``MapTile.way_ids``).
    """

    start: NDArray[np.float64]
    end: NDArray[np.float64]
    width: NDArray[np.float64]
    road: NDArray[np.int64]

    @classmethod
    def empty(cls) -> RoadSegments:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.width)

    @property
    def vector(self) -> NDArray[np.float64]:
        return self.end - self.start

    @property
    def length(self) -> NDArray[np.float64]:
        length: NDArray[np.float64] = np.hypot(self.vector[:, 0], self.vector[:, 1])
        return length

    @property
    def direction(self) -> NDArray[np.float64]:
        """Unit vectors from start to end; zero-length segments give (0, 0)."""
        length = self.length
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = self.vector / length[:, None]
        unit[length == 0] = 0.0
        return unit

    @property
    def yaw(self) -> NDArray[np.float64]:
        """ENU yaw of each segment (start to end), radians."""
        v = self.vector
        yaw: NDArray[np.float64] = np.arctan2(v[:, 1], v[:, 0])
        return yaw

    @cached_property
    def _columns(self) -> tuple[NDArray[np.float64], ...]:
        """Start x, start y, vector x, vector y and 1 / length² (0 for a point) as contiguous columns: a point's
        distance to them all is then a few whole-array operations (the node asks once a frame)."""
        v = self.vector
        length2 = np.einsum("ij,ij->i", v, v)
        inverse = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
        columns = (self.start[:, 0], self.start[:, 1], v[:, 0], v[:, 1])
        return (*(np.ascontiguousarray(c) for c in columns), inverse)

    def distance_to(self, x: float, y: float) -> NDArray[np.float64]:
        """Distance (m) from the point (x, y) to every segment."""
        sx, sy, vx, vy, inverse = self._columns
        dx, dy = x - sx, y - sy
        t = (dx * vx + dy * vy) * inverse
        np.clip(t, 0.0, 1.0, out=t)
        dx -= t * vx
        dy -= t * vy
        distance: NDArray[np.float64] = np.hypot(dx, dy)
        return distance

    def subset(self, index: np.ndarray) -> RoadSegments:
        return RoadSegments(self.start[index], self.end[index], self.width[index], self.road[index])


class MapTile:
    """Roads within ``radius_m`` of a centre, as road-area polygons and centreline segments.

    ``polygons[i]`` is the drivable surface of road ``i`` (a buffered way or an
    ``area:highway`` polygon), ``way_ids[i]`` its OSM id (negative for areas made
    from relations), ``highway[i]`` its class, ``names[i]`` its name ("" when it
    has none; :func:`~mapval_ros.map.roads.road_name`). The STRtree answers rectangle and
    polygon queries; :meth:`covers` says whether a circle lies inside the tile, so
    a holder knows when to load the next one.
    """

    def __init__(
        self,
        frame: LocalFrame,
        center_lat: float,
        center_lon: float,
        radius_m: float,
        polygons: np.ndarray,
        way_ids: np.ndarray,
        highway: np.ndarray,
        segments: RoadSegments,
        names: np.ndarray | None = None,
    ) -> None:
        if radius_m <= 0 or not math.isfinite(radius_m):
            raise ValueError(f"tile radius must be positive, got {radius_m}")
        self.frame = frame
        self.center_lat = float(center_lat)
        self.center_lon = float(center_lon)
        self.radius_m = float(radius_m)
        self.polygons = np.asarray(polygons, dtype=object)
        self.way_ids = np.asarray(way_ids, dtype=np.int64)
        self.highway = np.asarray(highway, dtype=object)
        self.segments = segments
        self.names = np.full(len(self.polygons), "", dtype=object) if names is None else np.asarray(names, dtype=object)
        if not (len(self.polygons) == len(self.way_ids) == len(self.highway) == len(self.names)):
            raise ValueError("polygons, way_ids, highway and names must have one entry per road")
        self.tree = STRtree(self.polygons)
        cx, cy = frame.to_local(self.center_lat, self.center_lon)
        self.center_xy = (float(cx), float(cy))

    def __len__(self) -> int:
        return len(self.polygons)

    def __repr__(self) -> str:
        return (
            f"MapTile({len(self)} roads, {len(self.segments)} segments, centre "
            f"{self.center_lat:.6f},{self.center_lon:.6f}, radius {self.radius_m:.0f} m)"
        )

    def to_local(self, lat: float | np.ndarray, lon: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.frame.to_local(lat, lon)

    def query(self, geometry: shapely.Geometry) -> np.ndarray:
        """Indices of the roads whose area intersects ``geometry`` (local metres), sorted."""
        return np.sort(self.tree.query(geometry, predicate="intersects"))

    def polygons_in(self, geometry: shapely.Geometry) -> NDArray[np.object_]:
        """Road-area polygons that intersect ``geometry`` (unclipped)."""
        polygons: NDArray[np.object_] = self.polygons[self.query(geometry)]
        return polygons

    def road_area(self, geometry: shapely.Geometry | None = None) -> shapely.Geometry:
        """The union of road area, clipped to ``geometry`` when given (for display and areas, not the hot path)."""
        polygons = self.polygons if geometry is None else self.polygons_in(geometry)
        union = shapely.union_all(polygons) if len(polygons) else shapely.Polygon()
        return union if geometry is None else shapely.intersection(union, geometry)

    def segments_near(self, x: float, y: float, radius_m: float) -> np.ndarray:
        """Indices of the centreline segments within ``radius_m`` of (x, y)."""
        if len(self.segments) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(self.segments.distance_to(x, y) <= radius_m)

    def covers(self, lat: float, lon: float, radius_m: float) -> bool:
        """True when the circle of ``radius_m`` around (lat, lon) lies inside this tile's circle."""
        x, y = self.frame.to_local(lat, lon)
        return self.covers_local(float(x), float(y), radius_m)

    def covers_local(self, x: float, y: float, radius_m: float) -> bool:
        """:meth:`covers` for a point in the tile's local metres."""
        return math.hypot(x - self.center_xy[0], y - self.center_xy[1]) + radius_m <= self.radius_m
