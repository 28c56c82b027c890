"""Errors injected into a rendered ground truth, with their visible area measured on the ground.

An injected error is a ground polygon in the vehicle frame painted with a wrong
label: a false positive (non-road ground beside the road painted road) or a
false negative (road ahead painted sidewalk or terrain). Its visible area of the
wrong kind is measured on the ground (:func:`visible_area`), so a test can compare
it with the validator's FP/FN areas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ..validation.camera import CameraModel
from ..validation.labels import ROAD
from .options import ERROR_PATCH_M
from .raycast import Render
from .world import SIDEWALK, TERRAIN, GroundRaster, Pose2D


@dataclass(frozen=True)
class InjectedError:
    """A prediction error painted over the ground truth: the ground polygon (vehicle frame, m),
    the label painted, and the visible ground area (m²) of the wrong kind inside it."""

    kind: str
    polygon: tuple[tuple[float, float], ...]
    label: int
    area_m2: float
    polygon_area_m2: float


def visible_area(
    camera: CameraModel,
    frame: Render,
    raster: GroundRaster,
    pose: Pose2D,
    polygon: shapely.Polygon,
    want_road: bool,
    step_m: float = 0.05,
) -> float:
    """Ground area (m²) inside ``polygon`` that the camera shows and whose map class is (not) road.

    Sampled on a ``step_m`` grid of ground points: each is projected into the image
    and counts when its pixel shows ground; this is the area a BEV of the painted
    pixels covers.
    """
    xmin, ymin, xmax, ymax = polygon.bounds
    grid_x, grid_y = np.meshgrid(np.arange(xmin + step_m / 2, xmax, step_m), np.arange(ymin + step_m / 2, ymax, step_m))
    gx, gy = grid_x.ravel(), grid_y.ravel()
    keep = shapely.contains_xy(polygon, gx, gy)
    gx, gy = gx[keep], gy[keep]
    u, v, valid = camera.project(np.column_stack([gx, gy, np.zeros_like(gx)]))
    col = np.clip(np.rint(np.nan_to_num(u)).astype(np.int64), 0, camera.width - 1)
    row = np.clip(np.rint(np.nan_to_num(v)).astype(np.int64), 0, camera.height - 1)
    seen = valid & frame.shows_ground[row, col]
    is_road = raster.lookup(*pose.to_world(gx, gy)) == ROAD
    return float(np.count_nonzero(seen & (is_road == want_road))) * step_m * step_m


_PATCH_STARTS_M = (9.0, 13.0, 7.0, 17.0, 21.0)


def _road_edge(raster: GroundRaster, pose: Pose2D, x: float, side: float, reach_m: float = 12.0) -> float | None:
    """Lateral distance (vehicle frame, m) from the vehicle's centre line to the road edge at ``x`` on one side."""
    offsets = np.arange(0.0, reach_m, 0.05)
    wx, wy = pose.to_world(np.full_like(offsets, x), side * offsets)
    off_road = np.flatnonzero(raster.lookup(wx, wy) != ROAD)
    return float(offsets[off_road[0]]) if len(off_road) and off_road[0] > 0 else None


def _candidates(
    raster: GroundRaster, pose: Pose2D, kind: str, rng: np.random.Generator, patch_m: tuple[float, float]
) -> list[shapely.Polygon]:
    """Patches of ``patch_m`` (length, width) to try, in a seeded order: for ``fp`` bands just outside the
    road edge on either side (road bleeding into the sidewalk); for ``fn`` patches on the vehicle's lane ahead."""
    length, width = patch_m
    patches = []
    for x0 in _PATCH_STARTS_M:
        if kind == "fp":
            for side in rng.permutation([-1.0, 1.0]):
                edge = _road_edge(raster, pose, x0 + length / 2, side)
                if edge is not None:
                    y0, y1 = sorted((side * edge, side * (edge + width)))
                    patches.append(shapely.box(x0, y0, x0 + length, y1))
        else:
            for dy in (0.0, 0.75, -0.75):
                patches.append(shapely.box(x0, dy - width / 2, x0 + length, dy + width / 2))
    return patches


def inject_error(
    camera: CameraModel,
    frame: Render,
    raster: GroundRaster,
    pose: Pose2D,
    kind: str,
    rng: np.random.Generator,
    min_area_m2: float = 8.0,
    patch_m: tuple[float, float] = ERROR_PATCH_M,
) -> tuple[np.ndarray, InjectedError | None]:
    """A prediction: the ground truth with a false-positive (``"fp"``: non-road ground beside the road
    painted road) or false-negative (``"fn"``: road ahead painted sidewalk or terrain) patch of
    ``patch_m`` (length along the road, width across it, m); ``"none"`` keeps it clean.

    The first candidate patch with at least ``min_area_m2`` of visible ground of the
    right kind is used (None when no candidate has). Only pixels that show ground
    inside the polygon are painted, so the patch's area on the ground is what a
    bird's-eye view of the prediction shows.
    """
    labels = frame.labels.copy()
    if kind == "none":
        return labels, None
    if kind not in ("fp", "fn"):
        raise ValueError(f"unknown error kind {kind!r}")
    want_road = kind == "fn"
    paint = ROAD if kind == "fp" else (SIDEWALK if rng.random() < 0.5 else TERRAIN)
    for polygon in _candidates(raster, pose, kind, rng, patch_m):
        area = visible_area(camera, frame, raster, pose, polygon, want_road)
        if area < min_area_m2:
            continue
        inside = frame.shows_ground & shapely.contains_xy(
            polygon, np.nan_to_num(frame.ground_x, nan=-1e9), np.nan_to_num(frame.ground_y, nan=-1e9)
        )
        labels[inside] = paint
        ring = tuple((round(float(x), 3), round(float(y), 3)) for x, y in polygon.exterior.coords[:-1])
        return labels, InjectedError(kind, ring, paint, round(area, 3), round(float(polygon.area), 3))
    return labels, None
