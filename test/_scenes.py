"""Hand-built scenes for the validation tests: a tile from shapely polygons, label images ray-cast
with the camera model (road from the polygons, vertical boxes for cars and walls, sky above)."""

from __future__ import annotations

import math

import numpy as np
import shapely

from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.map.tile import MapTile, RoadSegments
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel
from mapval_ros.validation.labels import NAME_TO_ID

LAT, LON = 49.8728, 8.6512  # Darmstadt

ROAD, SIDEWALK, BUILDING, FENCE, SKY, CAR, VEGETATION, EGO = (
    NAME_TO_ID[name] for name in ("road", "sidewalk", "building", "fence", "sky", "car", "vegetation", "ego vehicle")
)


def camera(width: int = 2048, height: int = 1024) -> CameraModel:
    cam = CameraModel.from_json(EXAMPLE_CALIBRATION)
    return cam if (width, height) == cam.image_size else cam.scaled(width, height)


def make_tile(polygons: list[shapely.Geometry], radius: float = 300.0) -> MapTile:
    n = len(polygons)
    return MapTile(
        LocalFrame(LAT, LON),
        LAT,
        LON,
        radius,
        np.array(polygons, dtype=object),
        np.arange(1, n + 1),
        np.array(["residential"] * n, dtype=object),
        RoadSegments.empty(),
    )


def pose_at(tile: MapTile, x: float, y: float, yaw: float) -> GeoPose:
    lat, lon = tile.frame.to_geodetic(x, y)
    return GeoPose(float(lat), float(lon), yaw)


def vehicle_to_local(x: np.ndarray, y: np.ndarray, px: float, py: float, yaw: float):
    c, s = math.cos(yaw), math.sin(yaw)
    return px + c * x - s * y, py + s * x + c * y


def render(
    cam: CameraModel,
    road: shapely.Geometry,
    pose_xy_yaw: tuple[float, float, float],
    boxes: list[tuple[float, float, float, float, float, int]] = (),
    off_road: int = SIDEWALK,
    ground_label=None,
) -> np.ndarray:
    """labelIds seen by ``cam`` for a vehicle at (x, y, yaw) in local metres.

    Ground points inside ``road`` (local metres) are road, others ``off_road`` (or
    ``ground_label(x_vehicle, y_vehicle)`` when given); ``boxes`` are vertical boxes
    (x0, x1, y0, y1, height, label) in the vehicle frame that hide what is behind them.
    """
    px, py, yaw = pose_xy_yaw
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    d = cam.rays(u, v)
    t = cam.position
    down = d[:, 2] < -1e-9
    lam = np.where(down, -t[2] / np.where(down, d[:, 2], -1.0), np.inf)
    gx, gy = t[0] + lam * d[:, 0], t[1] + lam * d[:, 1]
    labels = np.full(u.size, SKY, dtype=np.uint8)
    lx, ly = vehicle_to_local(gx[down], gy[down], px, py, yaw)
    on_road = shapely.contains_xy(road, lx, ly)
    other = (
        np.full(on_road.shape, off_road, dtype=np.uint8)
        if ground_label is None
        else ground_label(gx[down], gy[down]).astype(np.uint8)
    )
    labels[down] = np.where(on_road, ROAD, other)
    hit_t = lam.copy()
    for x0, x1, y0, y1, h, label in boxes:
        lo = np.array([x0, y0, 0.0])
        hi = np.array([x1, y1, h])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - t) / d
            t2 = (hi - t) / d
        near = np.nanmax(np.minimum(t1, t2), axis=1)
        far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (near <= far) & (far > 0) & (near < hit_t)
        labels[hit] = label
        hit_t = np.where(hit, near, hit_t)
    return labels.reshape(cam.height, cam.width)
