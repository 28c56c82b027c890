"""The joint least-squares fit of way offsets and pose changes, and the ways' widths (:mod:`.repair_fit` says why).

Unknowns: the lateral offset of each way seen in :data:`~.repair_fit.MIN_FRAMES`
frames or more, each such frame's position change, and the GPS's common error
(one east/north vector for the drive). Rows, each weighted by its σ: every valid
profile (``offset − normal · change = measured centre``), the map prior
(``offset = 0``) and each frame's GPS fix (``pose + change + common error = fix``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .repair_fit import (
    ITERATIONS,
    MAP_SIGMA_M,
    MIN_FRAMES,
    MIN_GPS_SIGMA_M,
    PAIR_SIGMA_M,
    FrameCells,
    Profiles,
    Ways,
    measure,
)

#: An offset is written when it is this many of its σ from zero.
SIGNIFICANT = 2.0


@dataclass(frozen=True)
class WayFit:
    """Per way (the order of :class:`~.repair_fit.Ways`): fitted or not, offset (m, left +) and its σ, width (m),
    frames of evidence, RMS residual of its profiles (m; NaN where not fitted)."""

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
        applied: NDArray[np.float64] = np.where(
            self.fitted & (np.abs(self.offset) >= SIGNIFICANT * self.offset_sigma), self.offset, 0.0
        )
        return applied


@dataclass(frozen=True)
class JointFit:
    """The ways' fit, the frames' poses after it (drive frame, (x, y, yaw)) and the GPS prior's σ used."""

    ways: WayFit
    poses: NDArray[np.float64]
    gps_sigma_m: float


def _solve(
    profiles: Profiles,
    ways: Ways,
    poses: NDArray[np.float64],
    start: NDArray[np.float64],
    correction: NDArray[np.float64],
    gps_sigma: float,
) -> tuple[
    NDArray[np.bool_],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.float64],
]:
    """One linearised solve: (fitted ways, offsets, pose changes (frames × 2), residual per profile, used profiles,
    the offsets' σ)."""
    n_ways = len(ways.ids)
    valid = profiles.intervals.valid
    frames_per_way = np.bincount(profiles.way[valid], minlength=n_ways)
    fitted = frames_per_way >= MIN_FRAMES
    used = np.flatnonzero(valid & fitted[profiles.way])
    change = np.zeros((len(poses), 2))
    offset = np.zeros(n_ways)
    sigma = np.full(n_ways, np.inf)
    if len(used) == 0:
        return fitted, offset, change, np.zeros(0), used, sigma
    way_col = np.cumsum(fitted) - 1
    frames_used = np.unique(profiles.frame[used])
    frame_col = np.full(len(poses), -1)
    frame_col[frames_used] = np.arange(len(frames_used))
    n_o, n_f = int(fitted.sum()), len(frames_used)
    cols = n_o + 2 * n_f + 2  # the last two: the GPS's common error (east, north)
    p, f = len(used), frame_col[profiles.frame[used]]
    rows = p + n_o + 2 * n_f
    a = np.zeros((rows, cols))
    b = np.zeros(rows)
    r = np.arange(p)
    a[r, way_col[profiles.way[used]]] = 1.0 / PAIR_SIGMA_M
    a[r, n_o + 2 * f] = -profiles.normal[used, 0] / PAIR_SIGMA_M
    a[r, n_o + 2 * f + 1] = -profiles.normal[used, 1] / PAIR_SIGMA_M
    b[:p] = profiles.intervals.centre[used] / PAIR_SIGMA_M
    a[p + np.arange(n_o), np.arange(n_o)] = 1.0 / MAP_SIGMA_M
    g = p + n_o + np.arange(2 * n_f)
    a[g, n_o + np.arange(2 * n_f)] = 1.0 / gps_sigma
    a[g, cols - 2 + np.arange(2 * n_f) % 2] = 1.0 / gps_sigma
    moved = poses[frames_used, :2] - start[frames_used, :2]
    b[g] = (correction[frames_used] - moved).ravel() / gps_sigma
    # Well posed: moving every pose and way together and the common error against them changes the profiles and
    # the GPS rows by nothing, but the ways' prior by something.
    normal = a.T @ a
    solution = np.linalg.solve(normal, a.T @ b)
    offset[fitted] = solution[:n_o]
    # Each offset's σ given the common GPS error (which the ways' prior holds, for all ways at once): how well the
    # frames place this way against the others.
    sigma[fitted] = np.sqrt(np.diag(np.linalg.inv(normal[:-2, :-2]))[:n_o])
    change[frames_used] = solution[n_o : n_o + 2 * n_f].reshape(n_f, 2)
    residual = (
        profiles.intervals.centre[used]
        - offset[profiles.way[used]]
        + np.einsum("ij,ij->i", profiles.normal[used], change[profiles.frame[used]])
    )
    return fitted, offset, change, residual, used, sigma


def _robust_sigma(deviation: NDArray[np.float64]) -> float:
    """σ of the GPS error per axis from the corrections (a median absolute deviation)."""
    if len(deviation) == 0:
        return MIN_GPS_SIGMA_M
    spread = 1.4826 * float(np.median(np.abs(deviation - np.median(deviation, axis=0))))
    return max(MIN_GPS_SIGMA_M, spread)


def fit_jointly(frames: list[FrameCells], ways: Ways) -> JointFit:
    """Offsets and widths of the ways the frames see, with the frames' positions, anchored (:mod:`.repair_fit`)."""
    start = np.array([f.pose for f in frames], dtype=np.float64).reshape(-1, 3)
    gps = np.array([f.gps for f in frames], dtype=np.float64).reshape(-1, 2)
    # The GPS fixes' σ: the spread of the corrections about their median, robustly (a correction that jumped to
    # the wrong street must not make every fix look that bad); they took the map's offsets in too, so it errs on
    # the side of the map.
    correction = gps - start[:, :2]
    gps_sigma = _robust_sigma(correction)
    poses = start.copy()
    offset = np.zeros(len(ways.ids))
    profiles = measure(frames, poses, ways, offset)
    for _ in range(ITERATIONS):
        fitted, offset, change, residual, used, sigma = _solve(profiles, ways, poses, start, correction, gps_sigma)
        poses[:, :2] += change
        profiles = measure(frames, poses, ways, offset)
    fitted, offset, change, residual, used, sigma = _solve(profiles, ways, poses, start, correction, gps_sigma)
    poses[:, :2] += change
    n_ways = len(ways.ids)
    width = ways.width.copy()
    frames_seen = np.zeros(n_ways, dtype=np.int64)
    rms = np.full(n_ways, math.nan)
    if len(used):
        way_of = profiles.way[used]
        frames_seen = np.bincount(way_of, minlength=n_ways)
        rms_num = np.bincount(way_of, weights=residual**2, minlength=n_ways)
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.where(frames_seen > 0, np.sqrt(rms_num / frames_seen), math.nan)
        widths = profiles.intervals.width[used]
        order = np.lexsort((widths, way_of))
        bounds = np.searchsorted(way_of[order], np.arange(n_ways + 1))
        for w in np.flatnonzero(fitted):  # a median per fitted way (a few dozen): robust to one bad profile
            width[w] = float(np.median(widths[order[bounds[w] : bounds[w + 1]]]))
    return JointFit(WayFit(fitted, np.where(fitted, offset, 0.0), width, frames_seen, rms, sigma), poses, gps_sigma)
