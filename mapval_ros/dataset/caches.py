"""What a run over many frames keeps between frames: the validators, the map's reach.

``validate`` and ``localize`` open the map once and walk a split frame by frame;
frames share a few calibrations, so one :class:`FrameValidator` serves each (and
consecutive frames lie close together, so one map tile serves many of them:
:class:`~mapval_ros.map.tile_cache.TileCache`).
"""

from __future__ import annotations

from ..errors import DatasetError
from ..geo import GeoPose, grow_box
from ..validation.bev import BevGrid
from ..validation.camera import CameraModel
from ..validation.roi import Roi
from ..validation.validator import FrameValidator


class ValidatorCache:
    """One :class:`FrameValidator` per distinct calibration and label image size (each one builds its warp tables)."""

    def __init__(self, grid: BevGrid | None, roi: Roi | None, occluders: str, edge_tolerance: float = 0.0) -> None:
        self.grid, self.roi, self.occluders, self.edge_tolerance = grid, roi, occluders, edge_tolerance
        self._validators: dict[tuple[CameraModel, tuple[int, int]], FrameValidator] = {}

    def __len__(self) -> int:
        return len(self._validators)

    def get(self, camera: CameraModel, image_size: tuple[int, int]) -> FrameValidator:
        key = (camera, image_size)
        if key not in self._validators:
            self._validators[key] = FrameValidator(
                camera, image_size, self.grid, self.roi, self.occluders, self.edge_tolerance
            )
        return self._validators[key]


class MapExtent:
    """The map's road extent grown by how far a frame can reach (its view, plus a search radius when correcting).

    A pose outside it cannot see a road of the map: its vehicle JSON (or pose
    file) is wrong for this map, and a number computed there would say nothing.
    """

    def __init__(self, bbox: tuple[float, float, float, float], reach_m: float) -> None:
        self.bbox = bbox
        self.reach_m = reach_m
        self._box = grow_box(bbox, reach_m)

    def check(self, name: str, pose: GeoPose) -> None:
        """Raise DatasetError when ``pose`` lies outside the grown extent."""
        min_lon, min_lat, max_lon, max_lat = self._box
        if not (min_lat <= pose.lat <= max_lat and min_lon <= pose.lon <= max_lon):
            b = self.bbox
            raise DatasetError(
                f"{name}: position {pose.lat:.6f}, {pose.lon:.6f} is more than {self.reach_m:.0f} m "
                f"outside the map's roads (lat {b[1]:.5f}..{b[3]:.5f}, lon {b[0]:.5f}..{b[2]:.5f})"
            )
