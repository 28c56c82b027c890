"""Each mapped way's real width and lateral offset, from the ground truth, fitted together with the frames' poses.

**Profiles.** A frame's ground-truth BEV cells (road, and ground that is not
road) go to the drive's metric frame at the frame's pose. Each cell belongs to
the way whose centreline is nearest; its signed lateral distance to that line is
the profile coordinate, left of the way's direction (the order of its nodes)
positive, as REP-103's y axis is left of x. Cells beyond a way's ends, or within
:data:`JUNCTION_CLEAR_M` of another way's road, say nothing about this way's
edges and are left out. Per frame and way the road occupies the interval of the
profile that holds the most road cells less ground cells (a maximum-sum run):
the 1-D road model that misclassifies fewest cells. Its middle is the road's
lateral offset from the mapped line in that frame, its length the width; both
edges need ground seen beyond them (:data:`MIN_EDGE_CELLS`) to count.

**Why the poses are fitted with the map.** The correction on the given map
moves each pose until the map fits the ground truth, and so takes a way's
offset into the pose: a frame that sees one straight road cannot tell a road
0.8 m left of its line from a GPS fix 0.8 m right. Offsets are told from pose
errors only where the same way is seen from frames whose other roads (a way
split along a street) or GPS fixes pin the pose otherwise; a junction does not:
two crossing lines fit any two offsets by moving the frame. So the fit is one
least-squares problem in both: per (frame, way) observation
``offset[way] − normal · pose_change[frame]`` equals the measured offset; each
way's offset has the prior N(0, :data:`MAP_SIGMA_M`²) (OpenStreetMap roads sit
within about a metre), each frame's pose the prior of its GPS fix (σ estimated
from the fit: :mod:`.repair_solve`). It is solved, the poses moved, the
profiles measured again, :data:`ITERATIONS` + 1 times (the nearest way of a
cell and the lines' curvature depend on the pose). The widths are the first
measurement's, at the corrected poses, where it shows the way's edges; with
precise poses the last one's (:func:`~.repair_solve._widths` says why).

**The anchor.** Moving every pose and every way by the same vector changes no
profile: the drive's overall position is fixed by the priors alone. Each frame's
GPS fix is its true position plus the GPS's common error of the drive (a datum,
a lever arm, the same few metres in every frame) plus its own noise; the common
error is an unknown of the fit, so the fixes pin the frames relative to each
other and a way's offset is what those fixes, averaged over the frames that see
it, say. What fixes the common position is the map's prior: its ways are right
on average. A common GPS error therefore stays in the poses and never moves the
map; what moves into the map is what the frames disagree with it about.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ..geo import LocalFrame
from ..map.roads import RoadArrays
from .repair_pairs import Tiles

#: The profile of a way reaches this far beyond its mapped half width (offsets and widths beyond it are not found).
MARGIN_M = 3.0
BIN_M = 0.1
#: A cell this close to another way's road (beyond its half width) is at a junction, not on this way's profile.
JUNCTION_CLEAR_M = 1.5
#: Ground cells within this band outside an edge are what shows the edge.
EDGE_BAND_M = 1.0
MIN_EDGE_CELLS = 5
MIN_ROAD_CELLS = 40
#: A way seen (both edges) in fewer frames stays as mapped. One is enough: a width is measured where the map fits the
#: frame's picture (its corrected pose, :func:`~.repair_solve._widths`), an offset is written only beyond its σ
#: (:mod:`.repair_solve`), and the study judges no frame on a map fitted to it.
MIN_FRAMES = 1
#: σ of one frame's offset and width measurement over a road seen at length (its pose's heading error swings the far
#: road), of a mapped way's offset and width (OpenStreetMap lines sit within about a metre, widths are guesses).
PAIR_SIGMA_M = 0.15
WIDTH_SIGMA_M = 0.2
MAP_SIGMA_M = 1.0
MAP_WIDTH_SIGMA_M = 0.8
#: A profile whose road is seen over a shorter length along the way than this is worth less: its σ is scaled by
#: ``hypot(1, FULL_VIEW_M / seen)``. Measured at the true poses of seven drives (worlds 5–8, 11, 12): profiles seen
#: over 12 m or more are within 0.09 m rms of the world's width, 0.05 m of its offset; seen over less than 12 m,
#: 0.4–0.7 m and 0.3–0.4 m, as far off as the map (a glimpse at the view's edge or past a corner).
FULL_VIEW_M = 15.0
#: The GPS prior's σ is at least this (a drive whose corrections are all tiny still has GPS error).
MIN_GPS_SIGMA_M = 0.5
ITERATIONS = 3


@dataclass(frozen=True)
class FrameCells:
    """One frame's ground-truth BEV cells (vehicle frame, m), its pose and GPS fix (x, y, yaw) in the drive frame, and
    the BEV's cell size (m: a cell's area is how much road it shows)."""

    name: str
    road: NDArray[np.float64]
    ground: NDArray[np.float64]
    pose: tuple[float, float, float]
    gps: tuple[float, float, float]
    cell_m: float

    @cached_property
    def reach_m(self) -> float:
        """How far from the vehicle its farthest cell lies: the map within this (and a profile's width) matters."""
        far = [float(np.hypot(c[:, 0], c[:, 1]).max()) for c in (self.road, self.ground) if len(c)]
        return max(far, default=0.0)

    @cached_property
    def road_tiles(self) -> Tiles:
        return Tiles.of(self.road)

    @cached_property
    def ground_tiles(self) -> Tiles:
        return Tiles.of(self.ground)


@dataclass(frozen=True)
class Ways:
    """The mapped road ways near the drive: centreline segments in the drive frame, and per way its attributes."""

    start: NDArray[np.float64]
    end: NDArray[np.float64]
    way: NDArray[np.int64]
    piece_start: NDArray[np.bool_]
    piece_end: NDArray[np.bool_]
    ids: NDArray[np.int64]
    names: NDArray[np.object_]
    highway: NDArray[np.object_]
    width: NDArray[np.float64]

    @classmethod
    def from_roads(cls, roads: RoadArrays, frame: LocalFrame) -> Ways:
        ids, first, way_of_piece = np.unique(roads.way_id, return_index=True, return_inverse=True)
        x, y = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
        xy = np.column_stack([x, y])
        piece = np.repeat(np.arange(len(roads)), roads.lengths)
        s = np.flatnonzero(piece[1:] == piece[:-1])
        s = s[np.any(xy[s] != xy[s + 1], axis=1)]
        starts, ends = roads.offsets[:-1], roads.offsets[1:] - 1
        return cls(
            xy[s],
            xy[s + 1],
            way_of_piece[piece[s]].astype(np.int64),
            np.isin(s, starts),
            np.isin(s + 1, ends),
            ids.astype(np.int64),
            roads.name[first],
            np.array([roads.classes[h] for h in roads.highway[first]], dtype=object),
            roads.width[first].astype(np.float64),
        )

    @property
    def reach_m(self) -> float:
        return float(self.width.max()) / 2 + MARGIN_M if len(self.width) else MARGIN_M

    def moved(self, offset: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every segment's ends with its way's line moved by ``offset`` (per way, m, left +)."""
        v = self.end - self.start
        normal = np.column_stack([-v[:, 1], v[:, 0]]) / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)[:, None]
        shift = normal * offset[self.way][:, None]
        return self.start + shift, self.end + shift

    @cached_property
    def vector(self) -> NDArray[np.float64]:
        """Per segment its end less its start."""
        vector: NDArray[np.float64] = self.end - self.start
        return vector

    @cached_property
    def length2(self) -> NDArray[np.float64]:
        """Per segment its squared length (m², at least 1e-12)."""
        length2: NDArray[np.float64] = np.maximum(np.einsum("ij,ij->i", self.vector, self.vector), 1e-12)
        return length2

    @cached_property
    def direction(self) -> NDArray[np.float64]:
        """Per segment its unit vector along the way."""
        v = self.vector
        direction: NDArray[np.float64] = v / np.hypot(v[:, 0], v[:, 1])[:, None]
        return direction

    def near_mask(
        self, x: float | NDArray[np.float64], y: float | NDArray[np.float64], radius: float | NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """Which segments come within ``radius`` of (x, y): per point (arrays of them) a row of segments."""
        x, y, radius = (np.asarray(q, dtype=np.float64)[..., None] for q in (x, y, radius))
        v = self.vector
        t = np.clip(((x - self.start[:, 0]) * v[:, 0] + (y - self.start[:, 1]) * v[:, 1]) / self.length2, 0.0, 1.0)
        d = np.hypot(self.start[:, 0] + t * v[:, 0] - x, self.start[:, 1] + t * v[:, 1] - y)
        near: NDArray[np.bool_] = d <= radius
        return near


@dataclass(frozen=True)
class Intervals:
    """Per profile (a frame and way): the road interval [low, high] (m, left +), its cell counts, and validity."""

    low: NDArray[np.float64]
    high: NDArray[np.float64]
    road_cells: NDArray[np.int64]
    valid: NDArray[np.bool_]

    @property
    def centre(self) -> NDArray[np.float64]:
        centre: NDArray[np.float64] = 0.5 * (self.low + self.high)
        return centre

    @property
    def width(self) -> NDArray[np.float64]:
        width: NDArray[np.float64] = self.high - self.low
        return width


def road_intervals(road: NDArray[np.float64], ground: NDArray[np.float64], edges: NDArray[np.float64]) -> Intervals:
    """The maximum-sum run of (road − ground) cells per profile; ``road``/``ground`` are (profiles, bins) counts.

    An edge falls somewhere in the empty bins between the last road and the first ground cell: it is put in the
    middle of them (cells are points 0.2 m apart, bins 0.1 m: most edges have an empty bin or two).
    """
    n, bins = road.shape
    gain = np.concatenate([np.zeros((n, 1)), np.cumsum(road - ground, axis=1)], axis=1)
    lowest = np.minimum.accumulate(gain, axis=1)
    hi = np.argmax(gain - lowest, axis=1)
    columns = np.arange(bins + 1)[None, :]
    lo = np.argmin(np.where(columns <= hi[:, None], gain, np.inf), axis=1)
    # For every boundary the next bin holding a cell (``bins`` when none): the end of the gap an edge is in.
    filled = np.concatenate([(road + ground) > 0, np.ones((n, 1), dtype=bool)], axis=1)
    next_filled = np.minimum.accumulate(np.where(filled, columns, bins)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(n)
    low = edges[0] + 0.5 * (lo + next_filled[rows, lo]) * (edges[1] - edges[0])
    high = edges[0] + 0.5 * (hi + next_filled[rows, hi]) * (edges[1] - edges[0])
    band = int(round(EDGE_BAND_M / (edges[1] - edges[0])))
    csum_road = np.concatenate([np.zeros((n, 1)), np.cumsum(road, axis=1)], axis=1)
    csum_ground = np.concatenate([np.zeros((n, 1)), np.cumsum(ground, axis=1)], axis=1)
    inside = csum_road[rows, hi] - csum_road[rows, lo]
    left_edge = csum_ground[rows, np.minimum(hi + band, bins)] - csum_ground[rows, hi]
    right_edge = csum_ground[rows, lo] - csum_ground[rows, np.maximum(lo - band, 0)]
    valid = (inside >= MIN_ROAD_CELLS) & (left_edge >= MIN_EDGE_CELLS) & (right_edge >= MIN_EDGE_CELLS) & (hi > lo)
    return Intervals(low, high, inside.astype(np.int64), valid)


@dataclass(frozen=True)
class Profiles:
    """The (frame, way) profiles of one pass: intervals, and each profile's frame, way, the way's left normal and the
    area of the road cells in its interval (m²)."""

    frame: NDArray[np.int64]
    way: NDArray[np.int64]
    normal: NDArray[np.float64]
    intervals: Intervals
    road_area_m2: NDArray[np.float64]

    def of_frames(self, frames: NDArray[np.int64], n_frames: int) -> Profiles:
        """The profiles of ``frames`` (ascending indices of the ``n_frames`` measured), numbered as those frames
        alone: what measuring them alone gives, as a frame's profiles are its own cells' against the ways."""
        number = np.full(n_frames, -1, dtype=np.int64)
        number[frames] = np.arange(len(frames))
        keep = np.flatnonzero(number[self.frame] >= 0)
        iv = self.intervals
        intervals = Intervals(iv.low[keep], iv.high[keep], iv.road_cells[keep], iv.valid[keep])
        return Profiles(number[self.frame[keep]], self.way[keep], self.normal[keep], intervals, self.road_area_m2[keep])

    @property
    def sigma_scale(self) -> NDArray[np.float64]:
        """Per profile the factor on its σ (:data:`FULL_VIEW_M`); the length of road it saw is its area over its
        width."""
        seen = self.road_area_m2 / np.maximum(self.intervals.width, BIN_M)
        scale: NDArray[np.float64] = np.hypot(1.0, FULL_VIEW_M / np.maximum(seen, 1e-3))
        return scale
