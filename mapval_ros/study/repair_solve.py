"""The joint least-squares fit of way offsets and pose changes, and the ways' widths (:mod:`.repair_fit` says why).

Unknowns: the lateral offset of each way seen in :data:`~.repair_fit.MIN_FRAMES`
frames or more, each such frame's position change, and the GPS's common error
(one east/north vector for the drive). Rows, each weighted by its σ: every valid
profile (``offset − normal · change = measured centre``), the map prior
(``offset = 0``), each frame's GPS fix (``pose + change + common error = fix``)
and the common error's weak prior (``common error = 0``).

**The GPS's σ** is what a way's offset is known to (docs/study.md, *Map
repair*), so it is estimated from the fit itself, not from the corrections
alone: a correction also holds the map's error (the pose moved until the map
fitted), and their spread says the GPS is worse than it is. After each solve
the fixes' residuals, each divided by its redundancy (the share of the row the
fit does not explain, ``1 − h`` of the hat matrix: the variance-component
estimate), give σ robustly (a median). A frame whose fix lies beyond
:data:`OUTLIER_SIGMAS` σ of its fitted pose disagrees with its correction (the
correction jumped to another street, or the fix did): it leaves the fit and the
added roads, and is drawn at its fix.

**Precise poses** (``mapval study --poses FILE --pose-sigma M``: RTK, a
localization stack) are their own fixes: each frame starts at its pose and is
anchored there with the σ given, not estimated (no GPS spread to learn), and the
common error's prior is that σ too (a pose true to M m is so on average). The
profiles then place each way on their own, from a single frame: its offset is
known to about a profile's σ instead of the GPS's over the frames that see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .repair_blocks import BlockSolution, Rows, solve_blocks
from .repair_fit import (
    ITERATIONS,
    MAP_SIGMA_M,
    MAP_WIDTH_SIGMA_M,
    MIN_FRAMES,
    MIN_GPS_SIGMA_M,
    PAIR_SIGMA_M,
    WIDTH_SIGMA_M,
    FrameCells,
    Profiles,
    Ways,
)
from .repair_measure import DriveCells, measure

#: The prior of the GPS's common error of a drive (a datum, a lever arm): metres, not tens; far weaker than the
#: map's, which holds the common position where the ways cross.
COMMON_GPS_SIGMA_M = 10.0
#: An offset (a width) is written when it is this many of its σ from zero (the mapped width): the fit knows the
#: line's error better than its size.
SIGNIFICANT = 1.0
#: A fix this many σ from its frame's fitted pose is not a GPS error but a correction on the wrong street.
OUTLIER_SIGMAS = 4.0
#: GPS rows with less redundancy than this (the fit follows them) are left out of its σ.
MIN_REDUNDANCY = 0.1
#: The median of a χ²(1) variable: a robust σ² is the median of squared normalised residuals over it.
_CHI2_1_MEDIAN = 0.4549


@dataclass(frozen=True)
class WayFit:
    """Per way (the order of :class:`~.repair_fit.Ways`): fitted or not, offset (m, left +) and its σ, the width the
    map gets (m), frames of evidence, RMS residual of its profiles (m; NaN where not fitted)."""

    fitted: NDArray[np.bool_]
    offset: NDArray[np.float64]
    width: NDArray[np.float64]
    frames: NDArray[np.int64]
    residual: NDArray[np.float64]
    offset_sigma: NDArray[np.float64]

    @property
    def applied_offset(self) -> NDArray[np.float64]:
        """The offsets the map gets: those beyond :data:`SIGNIFICANT` σ of their fit, else 0 (the line as mapped).

        Where the GPS is poor a way's offset is barely known (docs/study.md, *Map repair*); moving the line by a
        guess would trade the map's error for the fit's.
        """
        known = self.fitted & np.isfinite(self.offset_sigma)
        big = np.abs(self.offset) >= SIGNIFICANT * np.where(known, self.offset_sigma, np.inf)
        applied: NDArray[np.float64] = np.where(known & big, self.offset, 0.0)
        return applied


@dataclass(frozen=True)
class JointFit:
    """The ways' fit, the frames' poses after it (drive frame, (x, y, yaw)), the GPS's σ estimated, the frames left
    out as corrected on the wrong street (they stand at their fixes), the profiles of the fit's first pass (at the
    starting poses, the ways as mapped: a fold of these frames starts from them, :meth:`Profiles.of_frames`) and
    per frame the σ of its fitted position along the direction the fit knows it worst (m): from the profiles and
    the fixes where the fit held the frame, else the fixes' σ (a frame no fitted way held stays where it started).
    """

    ways: WayFit
    poses: NDArray[np.float64]
    gps_sigma_m: float
    outliers: NDArray[np.bool_]
    first_pass: Profiles
    position_sigma_m: NDArray[np.float64]


@dataclass(frozen=True)
class _Anchor:
    """How the frames are held at their fixes: the fixes' σ (m), whether it was given (precise poses: kept, not
    estimated), and the prior σ of their common error."""

    sigma: float
    given: bool = False

    @property
    def common_sigma(self) -> float:
        return min(COMMON_GPS_SIGMA_M, self.sigma) if self.given else COMMON_GPS_SIGMA_M

    def after(self, estimate: float) -> _Anchor:
        """The anchor of the next solve: the fit's σ ``estimate``, unless the σ was given."""
        return self if self.given else _Anchor(estimate)


@dataclass(frozen=True)
class _Solution:
    """One linearised solve: fitted ways, their offsets and σ, the frames' position changes, the profiles used and
    their residuals, the GPS σ re-estimated, the frames whose fix is an outlier and each frame's position σ (NaN where
    the solve did not hold it)."""

    fitted: NDArray[np.bool_]
    offset: NDArray[np.float64]
    sigma: NDArray[np.float64]
    change: NDArray[np.float64]
    used: NDArray[np.int64]
    residual: NDArray[np.float64]
    gps_sigma: float
    outliers: NDArray[np.bool_]
    position_sigma: NDArray[np.float64]


def _rows(
    profiles: Profiles,
    used: NDArray[np.int64],
    fitted: NDArray[np.bool_],
    frames_used: NDArray[np.int64],
    gps_rows: NDArray[np.float64],
    anchor: _Anchor,
) -> Rows:
    """The used profiles against the fitted ways' offsets and the used frames' changes, with the priors' weights."""
    way_col = np.cumsum(fitted) - 1
    frame_col = np.full(int(profiles.frame.max(initial=0)) + 1, -1)
    frame_col[frames_used] = np.arange(len(frames_used))
    return Rows(
        way=way_col[profiles.way[used]],
        frame=frame_col[profiles.frame[used]],
        normal=profiles.normal[used],
        centre=profiles.intervals.centre[used],
        gps=gps_rows,
        n_ways=int(fitted.sum()),
        profile_weight=PAIR_SIGMA_M**-2,
        prior_weight=MAP_SIGMA_M**-2,
        gps_weight=anchor.sigma**-2,
        common_weight=anchor.common_sigma**-2,
    )


def _gps_sigma(rows: Rows, blocks: BlockSolution, anchor: _Anchor) -> tuple[float, NDArray[np.float64]]:
    """The GPS's σ from its rows' residuals over their redundancies (the given σ when it was given), and each used
    frame's fix residual (σ units)."""
    residual = (rows.gps - blocks.change - blocks.common).ravel()
    redundancy = 1.0 - blocks.gps_leverage.ravel()
    # A row the fit can follow freely (a fix along the only road a frame sees) has no redundancy: its zero residual
    # says nothing about the GPS.
    told = redundancy >= MIN_REDUNDANCY
    sigma = anchor.sigma
    if anchor.given or not told.any():
        return sigma, np.hypot(residual[0::2], residual[1::2]) / sigma
    estimate = math.sqrt(float(np.median(residual[told] ** 2 / redundancy[told])) / _CHI2_1_MEDIAN)
    estimate = max(MIN_GPS_SIGMA_M, estimate)
    per_frame = np.hypot(residual[0::2], residual[1::2]) / estimate
    return estimate, per_frame


def _solve(
    profiles: Profiles, n_ways: int, gps_rows: NDArray[np.float64], anchor: _Anchor, outliers: NDArray[np.bool_]
) -> _Solution:
    """One linearised solve; ``gps_rows`` (frames × 2) is each fix less the frame's current position."""
    valid = profiles.intervals.valid & ~outliers[profiles.frame]
    frames_per_way = np.bincount(profiles.way[valid], minlength=n_ways)
    fitted = frames_per_way >= MIN_FRAMES
    used = np.flatnonzero(valid & fitted[profiles.way])
    change = np.zeros((len(gps_rows), 2))
    offset = np.zeros(n_ways)
    sigma = np.full(n_ways, np.inf)
    position_sigma = np.full(len(gps_rows), np.nan)
    if len(used) == 0:
        return _Solution(fitted, offset, sigma, change, used, np.zeros(0), anchor.sigma, outliers, position_sigma)
    frames_used = np.unique(profiles.frame[used])
    rows = _rows(profiles, used, fitted, frames_used, gps_rows[frames_used], anchor)
    # Well posed: moving every pose and way together and the common error against them changes the profiles and
    # the GPS rows by nothing, but the ways' prior by something; where no way crosses the others (every frame on
    # parallel streets) nothing but the common error's own weak prior holds the poses along them.
    blocks = solve_blocks(rows)
    offset[fitted] = blocks.offset
    # Each offset's σ given the common GPS error (which the ways' prior holds, for all ways at once): how well the
    # frames place this way against the others.
    sigma[fitted] = blocks.offset_sigma
    change[frames_used] = blocks.change
    position_sigma[frames_used] = blocks.position_sigma
    estimate, far = _gps_sigma(rows, blocks, anchor)
    outliers = outliers.copy()
    outliers[frames_used[far > OUTLIER_SIGMAS]] = True
    residual = (
        profiles.intervals.centre[used]
        - offset[profiles.way[used]]
        + np.einsum("ij,ij->i", profiles.normal[used], change[profiles.frame[used]])
    )
    return _Solution(fitted, offset, sigma, change, used, residual, estimate, outliers, position_sigma)


def _robust_sigma(deviation: NDArray[np.float64]) -> float:
    """σ of the GPS error per axis from the corrections (a median absolute deviation): the first solve's prior."""
    if len(deviation) == 0:
        return MIN_GPS_SIGMA_M
    spread = 1.4826 * float(np.median(np.abs(deviation - np.median(deviation, axis=0))))
    return max(MIN_GPS_SIGMA_M, spread)


def _widths(
    ways: Ways, first: Profiles, last: Profiles, solution: _Solution, outliers: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """Per way the width the map gets: the mapped width and its profiles' widths, each weighted by its σ (a glimpse
    counts little: :attr:`~.repair_fit.Profiles.sigma_scale`), where that differs from the mapped width by
    :data:`SIGNIFICANT` σ of its own; else the mapped width. Only the fitted ways get one, from the frames the fit
    kept (``outliers`` not).

    **A frame's profile of a way at its starting pose** (``first``, the fit's first pass), where the map as mapped
    fits its picture (the pose corrected on it); at its fitted pose (``last``, the profiles of the last
    ``solution``) only where the starting pose showed no two edges of the way (its correction put the frame
    elsewhere). Precise poses were not corrected on the map and are held where given: ``first`` is ``last``, whose
    junction test places the other ways' roads at their fitted offsets (world 12 at ``--pose-sigma 0.05``: the
    changed ways' width error 0.18 m rms against 0.21 m from the first pass). The fit moves a frame across the roads
    it sees, but along them only its fix holds it, and where the road bends or meets another a frame pulled along
    it measures the next stretch's road and ground across this one (world 8 of the calibration bench: Briegelweg,
    5.47 m in the world, 5.5 m at the corrected pose, 8.4 m at the fitted pose 6 m along the road, 8.1 m written,
    and a frame judged on that map lost a fifth of its IoM). On the calibration bench's learn drives (worlds 5–8,
    10–12) the fitted poses' profiles seen along are 0.21 m rms off the world's width, the starting poses' 0.13 m.

    **Weighted, not a median**: a median of the profiles let one short glimpse set a way seen in one or two frames
    (world 8: 3.8 m mapped, 4.3 m seen over 32 m and 2.8 m over 2.5 m, 4.26 m in the world; the median wrote 3.5 m,
    the half of the drive without the long view 2.8 m, and a frame of the other half lost a third of its IoS).
    """
    n_ways = len(ways.ids)
    fitted = solution.fitted
    at_start = np.flatnonzero(first.intervals.valid & ~outliers[first.frame] & fitted[first.way])
    used = solution.used[~outliers[last.frame[solution.used]]]
    moved = used[
        ~np.isin(last.frame[used] * n_ways + last.way[used], first.frame[at_start] * n_ways + first.way[at_start])
    ]
    way_of = np.concatenate([first.way[at_start], last.way[moved]])
    scale = np.concatenate([first.sigma_scale[at_start], last.sigma_scale[moved]])
    measured = np.concatenate([first.intervals.width[at_start], last.intervals.width[moved]])
    weight = 1.0 / (WIDTH_SIGMA_M * scale) ** 2
    total = np.bincount(way_of, weights=weight, minlength=n_ways) + 1.0 / MAP_WIDTH_SIGMA_M**2
    seen = np.bincount(way_of, weights=weight * measured, minlength=n_ways)
    estimate = (seen + ways.width / MAP_WIDTH_SIGMA_M**2) / total
    known = fitted & (np.abs(estimate - ways.width) >= SIGNIFICANT / np.sqrt(total))
    width: NDArray[np.float64] = np.where(known, estimate, ways.width)
    return width


def _way_fit(
    ways: Ways, profiles: Profiles, solution: _Solution, first: Profiles, outliers: NDArray[np.bool_]
) -> WayFit:
    """Per way: the solution's offset and σ, the width (:func:`_widths`, from the ``first`` pass), frames and RMS
    residual."""
    n_ways = len(ways.ids)
    frames_seen = np.zeros(n_ways, dtype=np.int64)
    rms = np.full(n_ways, math.nan)
    used = solution.used
    if len(used):
        way_of = profiles.way[used]
        frames_seen = np.bincount(way_of, minlength=n_ways)
        rms_num = np.bincount(way_of, weights=solution.residual**2, minlength=n_ways)
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.where(frames_seen > 0, np.sqrt(rms_num / frames_seen), math.nan)
    fitted = solution.fitted
    width = _widths(ways, first, profiles, solution, outliers)
    return WayFit(fitted, np.where(fitted, solution.offset, 0.0), width, frames_seen, rms, solution.sigma)


def fit_jointly(
    frames: list[FrameCells],
    ways: Ways,
    first_pass: Profiles | None = None,
    pose_sigma: float | None = None,
    cells: DriveCells | None = None,
) -> JointFit:
    """Offsets and widths of the ways the frames see, with the frames' positions, anchored (:mod:`.repair_fit`).

    ``first_pass``: the frames' profiles at their starting poses, the ways as mapped, when measured already (a fold's,
    in the whole drive's fit: a frame's profiles there are its own cells' against the ways, whatever the others).
    ``pose_sigma``: the fixes' σ when known (precise poses, the module doc), else estimated from the fit.
    ``cells``: the frames' cells as :func:`~.repair_measure.measure` takes them, when put together already.
    """
    start = np.array([f.pose for f in frames], dtype=np.float64).reshape(-1, 3)
    gps = np.array([f.gps for f in frames], dtype=np.float64).reshape(-1, 3)
    # The first solve's GPS σ: the spread of the corrections about their median, robustly (a correction that
    # jumped to the wrong street must not make every fix look that bad); later solves estimate it from the fit.
    anchor = _Anchor(_robust_sigma(gps[:, :2] - start[:, :2])) if pose_sigma is None else _Anchor(pose_sigma, True)
    poses = start.copy()
    offset = np.zeros(len(ways.ids))
    outliers = np.zeros(len(frames), dtype=bool)
    cells = cells if cells is not None else DriveCells.of(frames)
    first = first_pass if first_pass is not None else measure(cells, poses, ways, offset)
    for i in range(ITERATIONS + 1):
        profiles = first if i == 0 else measure(cells, poses, ways, offset)
        solution = _solve(profiles, len(ways.ids), gps[:, :2] - poses[:, :2], anchor, outliers)
        poses[:, :2] += solution.change
        offset, anchor, outliers = solution.offset, anchor.after(solution.gps_sigma), solution.outliers
    # A frame no fitted way held (its profiles all invalid) was not tested in the solve: it is here.
    outliers |= np.hypot(*(gps[:, :2] - poses[:, :2]).T) > OUTLIER_SIGMAS * anchor.sigma
    poses[outliers] = gps[outliers]
    # A frame the last solve did not hold is where it started, known as well as the fixes are.
    position_sigma = np.where(np.isnan(solution.position_sigma), anchor.sigma, solution.position_sigma)
    # Widths from the corrected poses' pass; precise poses (never corrected) the last pass's: :func:`_widths`.
    for_widths = first if pose_sigma is None else profiles
    return JointFit(
        _way_fit(ways, profiles, solution, for_widths, outliers), poses, anchor.sigma, outliers, first, position_sigma
    )
