"""Road that no mapped way explains, seen in two frames or more: the ways the map lacks.

After the joint fit every frame's ground-truth road cells are placed at the
fitted pose; a cell is explained when it lies within :data:`EXPLAINED_M` of a
way's repaired road (its line moved by its offset, its repaired width) or inside
a mapped road area. The unexplained cells are counted on a
:data:`RASTER_M` raster of the drive, once per frame; where two frames or more
saw them, connected patches of at least :data:`MIN_AREA_M2` confirm a road the
map lacks, and its extent is, by hysteresis as in edge detection, the connected
region seen by one frame or more that holds the patch: each frame looks some
40 m along the road, and two share only a part of it, so a road written as the
shared patch alone leaves the rest of what they saw to be judged unmapped. The
region becomes a new way: a straight centreline along its principal axis, its
width its area over its length (a driveway or a yard access road, the roads
OpenStreetMap misses most, is short and straight; cells farther than half the
widest road from the axis, a yard or a side patch, count in neither). One frame
is not enough: a frame's ground-truth label can be wrong, so a region no patch
of two frames confirms adds nothing. Only frames whose fitted position is known to
:data:`EXPLAINED_M` add cells (:func:`placed` says why): a road the map lacks is
mostly seen by frames with no mapped way near enough to place them, and written
where their GPS fixes put it, it is a wrong road for the map's reviewer and for
every frame judged against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from numpy.typing import NDArray

from .repair_fit import MARGIN_M, FrameCells, Ways
from .repair_pairs import SLACK_M, Batch, cell_pairs, near_tiles
from .repair_solve import JointFit

EXPLAINED_M = 1.5
RASTER_M = 0.5
MIN_FRAMES = 2
MIN_AREA_M2 = 15.0
MIN_LENGTH_M = 3.0
#: The added road's width is kept in what a one-lane to a two-lane service road measures.
WIDTH_RANGE_M = (2.5, 8.0)


@dataclass(frozen=True)
class AddedRoad:
    """A road the map lacks: its centreline ends (drive frame, m), width (m), area seen (m²), frames that saw it."""

    start: tuple[float, float]
    end: tuple[float, float]
    width: float
    area_m2: float
    frames: int


def placed(fit: JointFit) -> NDArray[np.bool_]:
    """The frames whose cells may add a road: those the fit kept whose position it knows to :data:`EXPLAINED_M` (its
    σ along the direction it knows it worst, :attr:`~.repair_solve.JointFit.position_sigma_m`).

    A cell is unexplained when it lies farther than :data:`EXPLAINED_M` from every repaired road, so a frame placed
    worse than that adds road where its pose error puts it. A frame on a road the map lacks usually has no mapped
    road in the correction's search radius and none in the fit: it stays at its fix, known to the GPS's σ the fit
    estimates (:attr:`~.repair_solve.JointFit.gps_sigma_m`: 3.5–6.1 m in the benches' drives at 5 m noise).
    World 8's only added road came from two such frames and lay 2.7–3.9 m north of the true way, turned 2.6°: the
    apply frames on it scored IoS 0.004 and 0 at their true poses. A frame that sees one straight mapped way is held
    across it by its profiles, along it by its fix alone: a driveway off that way lands where the fix puts it along
    the street. Frames at a junction, or at precise poses (``--poses --pose-sigma M``, M below the tolerance), or with
    a GPS that good, add what they see. A frame the fit left out (its fix and its correction disagree:
    :mod:`.repair_solve`) adds nothing: where it was is not known.
    """
    kept: NDArray[np.bool_] = ~fit.outliers & (fit.position_sigma_m <= EXPLAINED_M)
    return kept


def _unexplained(
    frames: list[FrameCells], fit: JointFit, ways: Ways, areas: shapely.Geometry | None
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The road cells of the frames placed well enough (:func:`placed`), at their fitted poses (drive frame), that
    lie farther than :data:`EXPLAINED_M` outside every repaired road and outside the road areas; and each one's
    frame. A segment farther than that and its half width from a cell cannot explain it: only the pairs nearer are
    measured (:mod:`.repair_pairs`)."""
    used = np.flatnonzero(placed(fit))
    poses = fit.poses[used]
    batch = Batch.of([frames[f].road for f in used], [frames[f].road_tiles for f in used])
    x, y = batch.in_drive(poses)
    points = np.column_stack([x, y])
    if len(ways.way) == 0:
        return points, batch.frame
    a, b = ways.moved(fit.ways.applied_offset)
    v, half = b - a, 0.5 * fit.ways.width[ways.way]
    reach = np.array([frames[f].reach_m for f in used]) + float(half.max()) + EXPLAINED_M + MARGIN_M
    tiles = near_tiles(batch, poses, ways.near_mask(poses[:, 0], poses[:, 1], reach), a, v)
    pr = cell_pairs(batch, tiles, tiles.nearest_m <= half[tiles.segment] + EXPLAINED_M + SLACK_M)
    j = pr.segment
    # Each pair's coordinates gathered once, from contiguous columns.
    vx, vy = np.ascontiguousarray(v[:, 0])[j], np.ascontiguousarray(v[:, 1])[j]
    dx, dy = x[pr.cell] - np.ascontiguousarray(a[:, 0])[j], y[pr.cell] - np.ascontiguousarray(a[:, 1])[j]
    t = np.clip((dx * vx + dy * vy) / np.maximum(np.einsum("ij,ij->i", v, v), 1e-12)[j], 0.0, 1.0)
    gap = np.hypot(dx - t * vx, dy - t * vy) - half[j]
    out = np.ones(len(points), dtype=bool)
    out[pr.cells[pr.of[gap <= EXPLAINED_M]]] = False
    if areas is not None and out.any():
        out[out] = ~shapely.contains_xy(areas, points[out, 0], points[out, 1])
    return points[out], batch.frame[out]


def _straight(xy: NDArray[np.float64], area: float, frames: int) -> AddedRoad | None:
    """The straight road along the principal axis of a region's raster cell centres ``xy``: its ends the cells'
    extent along the axis, its width their area over its length. Cells farther than half the widest road from the
    axis (a yard, a side patch) are left out of the extent and the area, so they neither stretch nor widen it."""
    mean = xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy - mean, full_matrices=False)
    axis = vt[0]
    on = np.abs((xy - mean) @ vt[1]) <= 0.5 * WIDTH_RANGE_M[1]
    along = (xy[on] - mean) @ axis
    length = float(along.max() - along.min()) + RASTER_M
    if length < MIN_LENGTH_M:
        return None
    start, end = mean + along.min() * axis, mean + along.max() * axis
    width = float(np.clip(area * on.mean() / length, *WIDTH_RANGE_M))
    return AddedRoad((float(start[0]), float(start[1])), (float(end[0]), float(end[1])), width, area, frames)


def _confirmed(counts: NDArray[np.int64]) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """The regions of a road the map lacks on the raster of per-frame ``counts``, by hysteresis: a patch seen by
    :data:`MIN_FRAMES` frames or more (closed, :data:`MIN_AREA_M2` or more) confirms a road; its extent is the
    region seen by one frame or more (closed) that holds it. Returns the labels of the one-frame regions and the
    confirmed ones' labels."""
    close = np.ones((3, 3), np.uint8)
    strong = cv2.morphologyEx((counts >= MIN_FRAMES).astype(np.uint8), cv2.MORPH_CLOSE, close)
    weak = cv2.morphologyEx((counts >= 1).astype(np.uint8), cv2.MORPH_CLOSE, close)  # holds strong: closing is monotone
    _, strong_labels, strong_stats, _ = cv2.connectedComponentsWithStats(strong, connectivity=8)
    big = strong_stats[:, cv2.CC_STAT_AREA] * RASTER_M * RASTER_M >= MIN_AREA_M2
    big[0] = False  # the background
    labels = np.asarray(cv2.connectedComponents(weak, connectivity=8)[1], dtype=np.int32)
    return labels, np.unique(labels[big[strong_labels]])


def find_added(frames: list[FrameCells], fit: JointFit, ways: Ways, areas: shapely.Geometry | None) -> list[AddedRoad]:
    """The roads the frames saw (confirmed by two frames or more, :func:`_confirmed`) that no mapped way or area
    explains, each over all the placed frames saw of it."""
    allpoints, frame = _unexplained(frames, fit, ways, areas)
    if len(allpoints) == 0:
        return []
    origin = allpoints.min(axis=0) - RASTER_M
    shape = tuple(int(n) for n in np.ceil((allpoints.max(axis=0) - origin) / RASTER_M).astype(int)[::-1] + 2)
    # Each frame's raster cells once (row-major indices), counted over the frames.
    size = shape[0] * shape[1]
    ij = ((allpoints - origin) / RASTER_M).astype(np.int64)
    frame_cell = np.unique(frame * size + ij[:, 1] * shape[1] + ij[:, 0])
    cell = frame_cell % size
    labels, confirmed = _confirmed(np.bincount(cell, minlength=size).reshape(shape))
    n = int(labels.max()) + 1
    seen_by = np.bincount(np.unique(frame_cell // size * n + labels.reshape(-1)[cell]) % n, minlength=n)
    area_of = np.bincount(labels.reshape(-1), minlength=n) * RASTER_M * RASTER_M
    added = []
    for k in confirmed[seen_by[confirmed] >= MIN_FRAMES]:
        rows, cols = np.nonzero(labels == k)
        xy = origin + (np.column_stack([cols, rows]) + 0.5) * RASTER_M
        road = _straight(xy, float(area_of[k]), int(seen_by[k]))
        if road is not None:
            added.append(road)
    return added
