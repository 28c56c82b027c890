"""What a run over many frames keeps between frames: the map tile, the validators, the map's reach.

``validate`` and ``localize`` open the map once and walk a split frame by frame;
consecutive frames lie close together, so one tile serves many of them, and
frames share a few calibrations, so one :class:`FrameValidator` serves each.
"""

from __future__ import annotations

import math
from typing import Protocol

from ..errors import DatasetError
from ..geo import M_PER_DEGREE, GeoPose
from ..map.source import RoadSource
from ..map.tile import MapTile
from ..validation.bev import BevGrid
from ..validation.camera import CameraModel
from ..validation.roi import Roi
from ..validation.validator import FrameValidator

#: Tile radius (m): a tile serves every frame within a few hundred metres.
TILE_RADIUS_M = 300.0


class Tiles(Protocol):
    """Where a run gets the tile around a pose: :class:`TileCache`, or the study's tiles on a fixed grid."""

    reach_m: float

    def around(self, pose: GeoPose) -> MapTile: ...


class TileCache:
    """The map opened once; the current tile reused while it covers a frame's view."""

    def __init__(self, source: RoadSource, reach_m: float, radius_m: float = TILE_RADIUS_M) -> None:
        self.source = source
        self.reach_m = reach_m
        self.radius_m = max(radius_m, 2.0 * reach_m)
        self.tile: MapTile | None = None
        self.loads = 0

    def around(self, pose: GeoPose) -> MapTile:
        if self.tile is None or not self.tile.covers(pose.lat, pose.lon, self.reach_m):
            self.tile = self.source.tile(pose.lat, pose.lon, self.radius_m)
            self.loads += 1
        return self.tile


class ValidatorCache:
    """One :class:`FrameValidator` per distinct calibration and label image size (each one builds its warp tables)."""

    def __init__(self, grid: BevGrid | None, roi: Roi | None, occluders: str) -> None:
        self.grid, self.roi, self.occluders = grid, roi, occluders
        self._validators: dict[tuple[CameraModel, tuple[int, int]], FrameValidator] = {}

    def __len__(self) -> int:
        return len(self._validators)

    def get(self, camera: CameraModel, image_size: tuple[int, int]) -> FrameValidator:
        key = (camera, image_size)
        if key not in self._validators:
            self._validators[key] = FrameValidator(camera, image_size, self.grid, self.roi, self.occluders)
        return self._validators[key]


class MapExtent:
    """The map's road extent grown by how far a frame can reach (its view, plus a search radius when correcting).

    A pose outside it cannot see a road of the map: its vehicle JSON (or pose
    file) is wrong for this map, and a number computed there would say nothing.
    """

    def __init__(self, bbox: tuple[float, float, float, float], reach_m: float) -> None:
        self.bbox = bbox
        self.reach_m = reach_m
        min_lon, min_lat, max_lon, max_lat = bbox
        dlat = reach_m / M_PER_DEGREE
        # A degree of longitude is shortest at the box's highest latitude: its margin is the widest, so no
        # pose within reach anywhere along the box is refused.
        coslat = max(math.cos(math.radians(max(abs(min_lat), abs(max_lat)))), 1e-6)
        dlon = reach_m / (M_PER_DEGREE * coslat)
        self._box = (min_lon - dlon, min_lat - dlat, max_lon + dlon, max_lat + dlat)

    def check(self, name: str, pose: GeoPose) -> None:
        """Raise DatasetError when ``pose`` lies outside the grown extent."""
        min_lon, min_lat, max_lon, max_lat = self._box
        if not (min_lat <= pose.lat <= max_lat and min_lon <= pose.lon <= max_lon):
            b = self.bbox
            raise DatasetError(
                f"{name}: position {pose.lat:.6f}, {pose.lon:.6f} is more than {self.reach_m:.0f} m "
                f"outside the map's roads (lat {b[1]:.5f}..{b[3]:.5f}, lon {b[0]:.5f}..{b[2]:.5f})"
            )
