"""A ray-cast frame of the generated town on one of its streets, with an error injected where the synth puts one:
what the attribution tests (core and node) name a road from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mapval_ros.geo import GeoPose
from mapval_ros.map.tile import MapTile
from mapval_ros.synth.injection import InjectedError, inject_error
from mapval_ros.synth.raycast import render
from mapval_ros.synth.world import GroundRaster, Pose2D
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel


@dataclass(frozen=True)
class StreetFrame:
    camera: CameraModel
    labels: np.ndarray
    error: InjectedError
    pose: GeoPose
    way_id: int
    truth: np.ndarray  # the labels without the error
    rgb: np.ndarray


def street_frame(
    tile: MapTile,
    street: str,
    kind: str,
    size: tuple[int, int] = (1024, 512),
    patch_m: tuple[float, float] = (8.0, 3.0),
    along_m: float = 5.0,
) -> StreetFrame:
    """On ``street``, ``along_m`` in from its first node on the right-hand lane, heading along it, with an error of
    ``kind`` (``fn``: on the lane ahead; ``fp``: beside the road) of ``patch_m`` (length, width)."""
    road = int(np.flatnonzero(tile.names == street)[0])
    segments = tile.segments.subset(np.flatnonzero(tile.segments.road == road))
    start, direction = segments.start[0], segments.direction[0]
    right = np.array([direction[1], -direction[0]])
    xy = start + along_m * direction + right * float(segments.width[0]) / 4.0
    pose = Pose2D(float(xy[0]), float(xy[1]), math.atan2(direction[1], direction[0]))
    camera = CameraModel.from_json(EXAMPLE_CALIBRATION).scaled(*size)
    raster = GroundRaster(tile, pose.x, pose.y)
    rng = np.random.default_rng(7)
    clean = render(camera, raster, [], pose, rng)
    labels, error = inject_error(camera, clean, raster, pose, kind, rng, patch_m=patch_m)
    assert error is not None, f"no {kind} patch fits on {street}"
    lat, lon = tile.frame.to_geodetic(pose.x, pose.y)
    geo = GeoPose(float(lat), float(lon), pose.yaw)
    return StreetFrame(camera, labels, error, geo, int(tile.way_ids[road]), clean.labels, clean.rgb)
