"""Road that no mapped way explains, seen in two frames or more: the ways the map lacks.

After the joint fit every frame's ground-truth road cells are placed at the
fitted pose; a cell is explained when it lies within :data:`EXPLAINED_M` of a
way's repaired road (its line moved by its offset, its repaired width) or inside
a mapped road area. The unexplained cells are counted on a
:data:`RASTER_M` raster of the drive, once per frame; where two frames or more
saw them, connected patches of at least :data:`MIN_AREA_M2` become new ways: a
straight centreline along the patch's principal axis, its width the patch's area
over its length (a driveway or a yard access road, the roads OpenStreetMap
misses most, is short and straight). One frame is not enough: a frame's
ground-truth label can be wrong, and its pose may still be off. A frame the fit
left out (its fix and its correction disagree: :mod:`.repair_solve`) adds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from numpy.typing import NDArray

from .repair_fit import MARGIN_M, FrameCells, Ways
from .repair_solve import JointFit

EXPLAINED_M = 1.5
RASTER_M = 0.5
MIN_FRAMES = 2
MIN_AREA_M2 = 15.0
MIN_LENGTH_M = 3.0
#: The added road's width is kept in what a one-lane to a two-lane service road measures.
WIDTH_RANGE_M = (2.5, 8.0)
_CHUNK = 8192


@dataclass(frozen=True)
class AddedRoad:
    """A road the map lacks: its centreline ends (drive frame, m), width (m), area seen (m²), frames that saw it."""

    start: tuple[float, float]
    end: tuple[float, float]
    width: float
    area_m2: float
    frames: int


def _unexplained(
    points: NDArray[np.float64],
    centre: tuple[float, float],
    reach: float,
    ways: Ways,
    fit: JointFit,
    areas: shapely.Geometry | None,
) -> NDArray[np.bool_]:
    """Which points (within ``reach`` of ``centre``) lie farther than :data:`EXPLAINED_M` outside every repaired
    road and outside the road areas."""
    a, b = ways.moved(fit.ways.applied_offset)
    half = 0.5 * fit.ways.width[ways.way]
    out = np.zeros(len(points), dtype=bool)
    if len(points) == 0 or len(a) == 0:
        return np.ones(len(points), dtype=bool)
    near = ways.near(centre[0], centre[1], reach + float(half.max()) + EXPLAINED_M + MARGIN_M)
    a, v2, half = a[near], (b - a)[near], half[near]
    if len(near) == 0:
        out[:] = True
    length2 = np.maximum(np.einsum("ij,ij->i", v2, v2), 1e-12)
    for lo in range(0, len(points) if len(near) else 0, _CHUNK):
        p = points[lo : lo + _CHUNK]
        dx, dy = p[:, 0:1] - a[None, :, 0], p[:, 1:2] - a[None, :, 1]
        t = np.clip((dx * v2[None, :, 0] + dy * v2[None, :, 1]) / length2[None, :], 0.0, 1.0)
        gap = np.hypot(dx - t * v2[None, :, 0], dy - t * v2[None, :, 1]) - half[None, :]
        out[lo : lo + _CHUNK] = gap.min(axis=1) > EXPLAINED_M
    if areas is not None and out.any():
        out[out] = ~shapely.contains_xy(areas, points[out, 0], points[out, 1])
    return out


def find_added(frames: list[FrameCells], fit: JointFit, ways: Ways, areas: shapely.Geometry | None) -> list[AddedRoad]:
    """The roads the frames saw (in two frames or more) that no mapped way or area explains."""
    per_frame = []
    for f, frame in enumerate(frames):
        if fit.outliers[f]:  # where it was is not known: its fix and its correction disagree
            continue
        pose = (float(fit.poses[f, 0]), float(fit.poses[f, 1]), float(fit.poses[f, 2]))
        points = frame.to_drive(frame.road, pose)
        per_frame.append(points[_unexplained(points, pose[:2], frame.reach_m, ways, fit, areas)])
    allpoints = np.concatenate(per_frame) if per_frame else np.zeros((0, 2))
    if len(allpoints) == 0:
        return []
    origin = allpoints.min(axis=0) - RASTER_M
    shape = tuple(int(n) for n in np.ceil((allpoints.max(axis=0) - origin) / RASTER_M).astype(int)[::-1] + 2)
    counts = np.zeros(shape, dtype=np.int32)
    cells_of = []
    for points in per_frame:
        ij = np.unique(((points - origin) / RASTER_M).astype(np.int64)[:, ::-1], axis=0)
        cells_of.append(ij)
        np.add.at(counts, (ij[:, 0], ij[:, 1]), 1)
    mask = cv2.morphologyEx((counts >= MIN_FRAMES).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    seen_by = np.zeros(n, dtype=np.int64)
    for ij in cells_of:
        seen_by[np.unique(labels[ij[:, 0], ij[:, 1]])] += 1
    added = []
    cell_area = RASTER_M * RASTER_M
    for k in range(1, n):
        area = float(stats[k, cv2.CC_STAT_AREA]) * cell_area
        if area < MIN_AREA_M2 or seen_by[k] < MIN_FRAMES:
            continue
        rows, cols = np.nonzero(labels == k)
        xy = origin + (np.column_stack([cols, rows]) + 0.5) * RASTER_M
        mean = xy.mean(axis=0)
        _, _, vt = np.linalg.svd(xy - mean, full_matrices=False)
        axis = vt[0]
        along = (xy - mean) @ axis
        length = float(along.max() - along.min()) + RASTER_M
        if length < MIN_LENGTH_M:
            continue
        start, end = mean + along.min() * axis, mean + along.max() * axis
        width = float(np.clip(area / length, *WIDTH_RANGE_M))
        added.append(
            AddedRoad((float(start[0]), float(start[1])), (float(end[0]), float(end[1])), width, area, int(seen_by[k]))
        )
    return added
