"""The paper's localization correction (Sec. III): a coarse grid of poses on the roads, then a fine one.

1. The road elements (centreline segments) within the search radius of the GPS position.
2. Coarse search: candidate positions every :data:`ALONG_STEP_M` along each
   segment and every :data:`ACROSS_STEP_M` across its width, heading = the
   segment's direction nearer the GPS heading; each scored by the validator's
   dice between the reference segmentation and the map at that pose; keep the best.
3. Fine search: a grid :data:`FINE_DIVISIONS` times finer between the best
   position and its nearest coarse neighbours (one step either way along and
   across, on the same segment and heading); keep the best.

Every candidate costs one map raster, so the cost grows with the road length in
the radius times its width; the heading is never refined beyond the road's.
"""

from __future__ import annotations

import math
from time import perf_counter

import numpy as np

from ..geo import GeoPose
from ..map.tile import MapTile
from ..validation.metrics import BevFrame
from ..validation.validator import FrameValidator
from .result import NO_ROAD_IN_RADIUS, LocalizationResult
from .search import DEFAULT_RADIUS_M, SearchArea, confidence, dice_at, finish, precheck, road_yaw_near, wrap

METHOD = "grid"
#: Coarse steps (m). The paper gives none; 1 m along keeps the candidate count near a thousand at a
#: 15 m radius, 0.5 m across resolves a lane position on a 6–8 m carriageway.
ALONG_STEP_M = 1.0
ACROSS_STEP_M = 0.5
FINE_DIVISIONS = 4


def _candidates(
    area: SearchArea, along_step: float, across_step: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Coarse positions on the segments in reach, within the radius: x, y, yaw and the segment of each."""
    seg = area.tile.segments
    xs, ys, yaws, owners = [np.zeros(0)], [np.zeros(0)], [np.zeros(0)], [np.zeros(0, dtype=np.int64)]
    for i in area.segments:
        length, width = float(seg.length[i]), float(seg.width[i])
        if length == 0.0:
            continue
        u = seg.direction[i]
        normal = np.array([-u[1], u[0]])
        t = np.arange(0.0, length + 1e-9, along_step)
        n_across = int(math.floor(width / across_step)) + 1
        o = (np.arange(n_across) - 0.5 * (n_across - 1)) * across_step
        tt, oo = np.meshgrid(t, o, indexing="ij")
        px = seg.start[i, 0] + u[0] * tt + normal[0] * oo
        py = seg.start[i, 1] + u[1] * tt + normal[1] * oo
        keep = np.hypot(px - area.x, py - area.y) <= area.radius
        yaw = float(seg.yaw[i])
        if abs(wrap(yaw - area.yaw)) > math.pi / 2:
            yaw = wrap(yaw + math.pi)
        xs.append(px[keep])
        ys.append(py[keep])
        yaws.append(np.full(keep.sum(), yaw))
        owners.append(np.full(keep.sum(), i))
    cat = np.concatenate
    return cat(xs), cat(ys), cat(yaws), cat(owners)


def grid_search(
    validator: FrameValidator,
    frame: BevFrame,
    tile: MapTile,
    gps: GeoPose,
    radius: float = DEFAULT_RADIUS_M,
    along_step: float = ALONG_STEP_M,
    across_step: float = ACROSS_STEP_M,
) -> LocalizationResult:
    """Correct ``gps`` by the paper's coarse-to-fine grid over the roads; ``frame`` is the reference BEV."""
    start = perf_counter()
    area = precheck(frame, validator.raster, tile, gps, radius, METHOD)
    if isinstance(area, LocalizationResult):
        return area.with_time(perf_counter() - start)
    raster = validator.raster
    scratch = np.empty(validator.grid.shape, dtype=bool)
    dice_before = dice_at(frame, raster, area, area.x, area.y, area.yaw, scratch)
    x, y, yaw, owner = _candidates(area, along_step, across_step)
    if len(x) == 0:
        # Segments that only graze the radius: none of their sampled positions lies inside it.
        return LocalizationResult.not_corrected(METHOD, gps, NO_ROAD_IN_RADIUS, dice_before, perf_counter() - start)
    score = np.array([dice_at(frame, raster, area, x[k], y[k], yaw[k], scratch) for k in range(len(x))])
    score = np.nan_to_num(score, nan=-1.0)
    best = int(np.argmax(score))
    xy = np.stack([x, y], axis=1)
    margins = confidence(xy, score, road_yaw_near(area, x[best], y[best], yaw[best]))

    # Fine grid between the best and its coarse neighbours, on the same segment and heading.
    i = owner[best]
    u = area.tile.segments.direction[i]
    normal = np.array([-u[1], u[0]])
    steps = np.arange(-FINE_DIVISIONS, FINE_DIVISIONS + 1) / FINE_DIVISIONS
    da, do = np.meshgrid(steps * along_step, steps * across_step, indexing="ij")
    fx = x[best] + u[0] * da.ravel() + normal[0] * do.ravel()
    fy = y[best] + u[1] * da.ravel() + normal[1] * do.ravel()
    fine = np.array([dice_at(frame, raster, area, fx[k], fy[k], yaw[best], scratch) for k in range(len(fx))])
    fine = np.nan_to_num(fine, nan=-1.0)
    k = int(np.argmax(fine))
    fx_k, fy_k, yaw_k = float(fx[k]), float(fy[k]), float(yaw[best])
    road_yaw = road_yaw_near(area, fx_k, fy_k, yaw_k)
    result = finish(area, frame, raster, METHOD, fx_k, fy_k, yaw_k, dice_before, margins, len(x) + len(fx), road_yaw)
    return result.with_time(perf_counter() - start)
