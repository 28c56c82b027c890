"""The frames' profiles at their poses (:mod:`.repair_fit` says what a profile is): all frames' cells at once.

Each cell's nearest segment and the junction test are measured on the pairs
:mod:`.repair_pairs` keeps, exactly what every pair would give: a kept cell's
nearest segment lies within its half width and :data:`~.repair_fit.MARGIN_M`
of it, and no farther than the nearest segment of its tile can be from any of
the tile's cells; a way's road is within :data:`~.repair_fit.JUNCTION_CLEAR_M`
of a cell only if its line is within that, its half width and its offset. A
cell whose nearest segment is left out is farther from every segment than any
kept cell from its own, and is not kept either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .repair_fit import BIN_M, JUNCTION_CLEAR_M, MARGIN_M, FrameCells, Intervals, Profiles, Ways, road_intervals
from .repair_pairs import SLACK_M, Batch, Pairs, cell_pairs, near_tiles


@dataclass(frozen=True)
class Assigned:
    """Cells on a way's profile: the frame, way (index), lateral coordinate (m, left +), segment index, and the
    cell (index in its batch: the cells come in tile order)."""

    frame: NDArray[np.int64]
    way: NDArray[np.int64]
    lateral: NDArray[np.float64]
    segment: NDArray[np.int64]
    cell: NDArray[np.int64]


def _pairs(
    ways: Ways, batch: Batch, poses: NDArray[np.float64], near: NDArray[np.bool_], offset: NDArray[np.float64]
) -> Pairs:
    """The (cell, segment) pairs that can decide a cell's nearest segment or its junction test (module doc)."""
    tiles = near_tiles(batch, poses, near, ways.start, ways.vector)
    half = 0.5 * ways.width[ways.way]
    has = np.flatnonzero(np.diff(tiles.bounds) > 0)
    reach = np.full(len(batch.radius), -np.inf)
    if len(has):
        farthest = np.minimum.reduceat(tiles.nearest_m + 2 * batch.radius[tiles.tile], tiles.bounds[has])
        # A tile whose cells are all farther from every segment than its half width and the margin keeps none.
        on = np.minimum.reduceat(tiles.nearest_m - half[tiles.segment], tiles.bounds[has]) <= MARGIN_M + SLACK_M
        reach[has[on]] = np.minimum(float(half.max()) + MARGIN_M, farthest[on])
    junction = half + np.abs(offset[ways.way]) + JUNCTION_CLEAR_M
    near_enough = tiles.nearest_m <= np.maximum(reach[tiles.tile], junction[tiles.segment]) + SLACK_M
    return cell_pairs(batch, tiles, near_enough & np.isfinite(reach[tiles.tile]))


def _nearest(pr: Pairs, dist: NDArray[np.float64]) -> NDArray[np.int64]:
    """Per cell its pair with the nearest segment, the first of equals (as an argmin over all of them); a single
    cell's only pair is its own. The others' pairs are compared a place at a time (most have two or three: a loop of
    a few steps over fewer cells each, cheaper than two reductions over all pairs)."""
    s = pr.single
    start = pr.start[s:]
    count = np.diff(start, append=len(dist))
    best, least = start.copy(), dist[start]
    for place in range(1, int(count.max(initial=1))):
        more = np.flatnonzero(count > place)
        at = start[more] + place
        nearer = dist[at] < least[more]
        more, at = more[nearer], at[nearer]
        least[more], best[more] = dist[at], at
    return np.concatenate([np.arange(s, dtype=np.int64), best])


def assign(
    ways: Ways, batch: Batch, poses: NDArray[np.float64], near: NDArray[np.bool_], offset: NDArray[np.float64]
) -> Assigned:
    """The ``batch``'s cells that lie on a way's profile at the frames' ``poses``, each measured against the
    segments ``near`` (frames × segments) its frame, with their way and lateral coordinate.

    ``offset`` (per way, m) places each way's road for the junction test; the lateral coordinate is from the mapped
    line.
    """
    pr = _pairs(ways, batch, poses, near, offset)
    if len(pr.segment) == 0:
        none = np.zeros(0, np.int64)
        return Assigned(none, none, np.zeros(0), none, none)
    j = pr.segment
    x, y = batch.in_drive(poses)
    dx, dy = x[pr.cell] - ways.start[:, 0][j], y[pr.cell] - ways.start[:, 1][j]
    vx, vy = ways.vector[:, 0][j], ways.vector[:, 1][j]
    t_raw = (dx * vx + dy * vy) / ways.length2[j]
    t = np.clip(t_raw, 0.0, 1.0)
    dist = np.hypot(dx - t * vx, dy - t * vy)
    signed = np.where(vx * dy - vy * dx >= 0, dist, -dist)
    first = _nearest(pr, dist)
    k, lat, t_k = j[first], signed[first], t_raw[first]
    way, half = ways.way[k], 0.5 * ways.width[ways.way]
    # How far each cell is outside the road of every other way (that way's line moved by its offset): a single
    # cell's one segment is of its own way, so only the others' pairs are measured.
    m = slice(pr.single, None)
    way_j, half_j = ways.way[j[m]], half[j[m]]
    outside = np.abs(signed[m] - offset[way_j]) - half_j
    outside = np.where(t[m] == t_raw[m], outside, np.maximum(outside, dist[m] - half_j))
    outside[way_j == way[pr.of[m]]] = np.inf
    clear = np.ones(len(pr.cells), dtype=bool)
    if len(outside):
        clear[pr.single :] = np.minimum.reduceat(outside, pr.start[pr.single :] - pr.single) > JUNCTION_CLEAR_M
    beyond = ((t_k < 0) & ways.piece_start[k]) | ((t_k > 1) & ways.piece_end[k])
    keep = (np.abs(lat) <= half[k] + MARGIN_M) & ~beyond & clear
    cells = pr.cells[keep]
    return Assigned(batch.frame[cells], way[keep], lat[keep], k[keep], cells)


def _no_profiles() -> Profiles:
    empty = Intervals(np.zeros(0), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool))
    return Profiles(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), empty, np.zeros(0))


#: The frames are measured in runs of about this many cells (road and ground), one run at a time: a run's pairs
#: (a few arrays of ~1.3 a cell) stay in the CPU's caches, where the whole drive's at once did not and cost more a
#: frame the longer the drive (docs/benchmarks.md, *The repair's fits on a long drive*).
RUN_CELLS = 200_000


@dataclass(frozen=True)
class DriveCells:
    """Frames' cells as :func:`measure` takes them, put together once for the fit's passes: per run of frames
    (:data:`RUN_CELLS`) its road and its ground cells (:class:`~.repair_pairs.Batch`), and the runs' first frames
    (then the number of frames); per frame the reach of its cells (m) and a cell's area (m²)."""

    road: tuple[Batch, ...]
    ground: tuple[Batch, ...]
    first: tuple[int, ...]
    reach_m: NDArray[np.float64]
    cell_area_m2: NDArray[np.float64]

    @classmethod
    def of(cls, frames: list[FrameCells]) -> DriveCells:
        count = np.array([len(f.road) + len(f.ground) for f in frames], dtype=np.int64)
        run = (np.cumsum(count) - count) // RUN_CELLS
        first = [0, *(int(i) for i in np.flatnonzero(np.diff(run)) + 1), len(frames)] if len(frames) else [0]
        runs = [frames[a:b] for a, b in zip(first[:-1], first[1:], strict=True)]
        return cls(
            tuple(Batch.of([f.road for f in r], [f.road_tiles for f in r]) for r in runs),
            tuple(Batch.of([f.ground for f in r], [f.ground_tiles for f in r]) for r in runs),
            tuple(first),
            np.array([f.reach_m for f in frames], dtype=np.float64),
            np.array([f.cell_m**2 for f in frames], dtype=np.float64),
        )

    def without(self, start: int, stop: int) -> DriveCells:
        """These frames but ``start`` to ``stop`` − 1 (a fold's, from the whole drive's), numbered as the rest alone:
        each run less those frames, in one or two pieces, sliced from its batches, not put together again (a
        frame's profiles are its own cells' against the ways, whatever the run)."""
        road, ground, first = [], [], [0]
        for r, (a, b) in enumerate(zip(self.first[:-1], self.first[1:], strict=True)):
            for lo, hi in ((a, min(b, start)), (max(a, stop), b)):
                if lo < hi:
                    road.append(self.road[r].frames(lo - a, hi - a))
                    ground.append(self.ground[r].frames(lo - a, hi - a))
                    first.append(first[-1] + hi - lo)
        kept = np.r_[0:start, stop : len(self.reach_m)]
        return DriveCells(tuple(road), tuple(ground), tuple(first), self.reach_m[kept], self.cell_area_m2[kept])


def _histogram(
    slot: NDArray[np.int64], lateral: NDArray[np.float64], n_profiles: int, half_range: float, bins: int
) -> NDArray[Any]:
    """Per profile (each cell's ``slot``) the cells' counts in its ``bins`` of :data:`~.repair_fit.BIN_M` from
    ``-half_range``."""
    b = np.clip(((lateral + half_range) / BIN_M).astype(np.int64), 0, bins - 1)
    return np.bincount(slot * bins + b, minlength=n_profiles * bins).reshape(n_profiles, bins)


def _main_segment(
    road: Assigned, group: NDArray[np.int64], n_groups: int, n_frames: int, n_segments: int, n_cells: int
) -> NDArray[np.int64]:
    """Per profile (``group`` of each road cell) the way's segment there: the one holding most of the frame's road
    cells on it (of equals, the segment of the last cell in the frame's order: each cell's key is unique)."""
    on_segment = road.frame * n_segments + road.segment
    counts = np.bincount(on_segment, minlength=n_frames * n_segments)
    key = counts[on_segment] * n_cells + road.cell
    best = np.full(n_groups, -1, dtype=np.int64)
    np.maximum.at(best, group, key)
    at = np.flatnonzero(key == best[group])
    segment = np.empty(n_groups, dtype=np.int64)
    segment[group[at]] = road.segment[at]
    return segment


def _run_profiles(
    road_cells: Batch,
    ground_cells: Batch,
    reach_m: NDArray[np.float64],
    poses: NDArray[np.float64],
    ways: Ways,
    offset: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], Intervals]:
    """One run of frames' profiles (:func:`measure`): each one's frame (of the run), way, the way's direction there
    and its road interval."""
    half_range = ways.reach_m
    edges = np.arange(-half_range, half_range + BIN_M / 2, BIN_M)
    bins = len(edges) - 1
    near = ways.near_mask(poses[:, 0], poses[:, 1], reach_m + half_range)
    road = assign(ways, road_cells, poses, near, offset)
    ground = assign(ways, ground_cells, poses, near, offset)
    n_ways = len(ways.ids)
    # The (frame, way) keys seen, ascending, and each one's slot among them: a count over the run's few thousand
    # keys, not a sort of its cells'.
    road_key = road.frame * n_ways + road.way
    has = np.bincount(road_key, minlength=len(poses) * n_ways) > 0
    seen = np.flatnonzero(has)
    number = np.cumsum(has) - 1
    road_slot = number[road_key]
    key = ground.frame * n_ways + ground.way
    ok = has[key]  # a ground cell whose frame saw no road of its way is on no profile
    slot = number[key]
    road_hist = _histogram(road_slot, road.lateral, len(seen), half_range, bins)
    ground_hist = _histogram(slot[ok], ground.lateral[ok], len(seen), half_range, bins)
    d = ways.direction[_main_segment(road, road_slot, len(seen), len(poses), len(ways.way), road_cells.x.size)]
    return seen // n_ways, seen % n_ways, d, road_intervals(road_hist, ground_hist, edges)


def measure(cells: DriveCells, poses: NDArray[np.float64], ways: Ways, offset: NDArray[np.float64]) -> Profiles:
    """Every frame's profiles at ``poses`` (frames × (x, y, yaw)): one histogram of road and one of ground cells
    per (frame, way), profiles frame after frame, ways in order; a run of frames at a time (:data:`RUN_CELLS`: a
    frame's profiles are its own cells' against the ways, whatever the other frames)."""
    if len(cells.reach_m) == 0 or len(ways.way) == 0:
        return _no_profiles()
    runs = []
    for road, ground, a, b in zip(cells.road, cells.ground, cells.first[:-1], cells.first[1:], strict=True):
        frame, way, d, iv = _run_profiles(road, ground, cells.reach_m[a:b], poses[a:b], ways, offset)
        runs.append((frame + a, way, d, iv))
    frame, way, d = (np.concatenate([r[i] for r in runs]) for i in range(3))
    intervals = Intervals(*(np.concatenate([getattr(r[3], k) for r in runs]) for k in Intervals.__dataclass_fields__))
    area = intervals.road_cells * cells.cell_area_m2[frame]
    return Profiles(frame, way, np.column_stack([-d[:, 1], d[:, 0]]), intervals, area)
