"""The joint fit on a hand-made drive: four parallel streets, each off its mapped line, frames with known GPS noise.

Each frame's corrected pose is where the given map fits its picture (the street's offset taken into the pose),
its fix the true pose plus N(0, 1 m²) per axis: what the fit must tell apart.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from _osm import local_roads
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map
from mapval_ros.study.repair_fit import FrameCells, Ways
from mapval_ros.study.repair_solve import WayFit, _robust_sigma, fit_jointly

LAT, LON = 49.87, 8.66
STREETS_Y = (0.0, 40.0, 80.0, 120.0)
#: The world's offsets of the four streets (m, north: left of a way drawn west to east).
OFFSETS = (1.2, -1.2, 1.2, -1.2)
HALF_WIDTH = 2.5
GPS_SIGMA = 1.0
FRAMES_X = (-150.0, -90.0, -30.0, 30.0, 90.0, 150.0)


def _view() -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(5.0, 40.0, 0.2) + 0.1, np.arange(-18.0, 18.0, 0.2) + 0.1)
    return np.column_stack([xs.ravel(), ys.ravel()])


def _frame(name: str, x: float, street: int, fix_error: tuple[float, float]) -> FrameCells:
    """A frame heading east in the right lane of ``street``: ground truth from the world, pose as corrected."""
    road_y = STREETS_Y[street] + OFFSETS[street]
    true_y = road_y - HALF_WIDTH / 2
    cells = _view()
    on_road = np.abs(true_y + cells[:, 1] - road_y) < HALF_WIDTH
    corrected = (x, true_y - OFFSETS[street], 0.0)
    fix = (x + fix_error[0], true_y + fix_error[1], 0.0)
    return FrameCells(name, cells[on_road], cells[~on_road], corrected, fix, 0.2)


def _drive(tmp_path: Path) -> tuple[Ways, list[FrameCells], np.ndarray]:
    """The streets' ways, the frames, and their fixes' errors (frames × (east, north))."""
    points = [(x, y) for y in STREETS_Y for x in (-200.0, 0.0, 200.0)]
    ways_nodes = [[3 * k + 1, 3 * k + 2, 3 * k + 3] for k in range(len(STREETS_Y))]
    path = local_roads(tmp_path / "streets.osm", LAT, LON, points, ways_nodes, 2 * HALF_WIDTH)
    ways = Ways.from_roads(open_map(path).roads, LocalFrame(LAT, LON))
    noise = np.random.default_rng(7).normal(0.0, GPS_SIGMA, (len(STREETS_Y) * len(FRAMES_X), 2))
    frames = [
        _frame(f"f{s}_{i}", x, s, tuple(noise[s * len(FRAMES_X) + i]))
        for s in range(len(STREETS_Y))
        for i, x in enumerate(FRAMES_X)
    ]
    return ways, frames, noise


def test_offsets_come_from_the_fixes_and_the_gps_sigma_from_the_fit_not_the_corrections(tmp_path: Path) -> None:
    ways, frames, noise = _drive(tmp_path)
    drawn = float(np.std(noise[:, 1]))  # across the streets: the only errors a picture of one street can tell
    corrections = np.array([np.subtract(f.gps[:2], f.pose[:2]) for f in frames])
    # The corrections hold the streets' offsets (±1.2 m across): their spread says the GPS is worse than it is.
    assert _robust_sigma(corrections) > 1.5 * drawn
    fit = fit_jointly(frames, ways)
    assert fit.gps_sigma_m == pytest.approx(drawn, abs=0.15)
    order = np.argsort([np.mean(ways.start[ways.way == w, 1]) for w in range(len(ways.ids))])
    assert fit.ways.fitted.all() and fit.ways.frames[order].tolist() == [len(FRAMES_X)] * len(STREETS_Y)
    # Six fixes of σ 1 m place a street to about 0.4 m; the map's prior (σ 1 m) shrinks it a little.
    assert np.abs(fit.ways.offset[order] - OFFSETS).max() < 0.6
    assert np.all(np.sign(fit.ways.applied_offset[order]) == np.sign(OFFSETS))
    assert fit.ways.width[order] == pytest.approx(2 * HALF_WIDTH, abs=0.15)
    assert not fit.outliers.any()


def test_a_frame_whose_fix_disagrees_with_its_correction_leaves_the_fit(tmp_path: Path) -> None:
    ways, frames, _ = _drive(tmp_path)
    plain = fit_jointly(frames, ways)
    jumped = _frame("jumped", 60.0, 0, (0.0, 12.0))  # the fix 12 m north of the street the frame is on
    fit = fit_jointly([*frames, jumped], ways)
    assert np.flatnonzero(fit.outliers).tolist() == [len(frames)]
    assert fit.poses[-1] == pytest.approx(jumped.gps)
    assert fit.ways.offset == pytest.approx(plain.ways.offset, abs=0.05)


def test_an_offset_is_written_only_beyond_its_sigma() -> None:
    # 0.5 m known to 0.4 m is written (1σ), known to 0.6 m is not; a way no frame placed (σ ∞) stays as mapped.
    offset, sigma = np.array([0.5, 0.5, -0.9, 0.7]), np.array([0.4, 0.6, 0.3, np.inf])
    n = len(offset)
    fit = WayFit(np.array([True, True, True, True]), offset, np.full(n, 4.0), np.ones(n, int), np.zeros(n), sigma)
    assert fit.applied_offset.tolist() == [0.5, 0.0, -0.9, 0.0]


def test_precise_poses_place_a_way_seen_in_one_frame_that_five_metre_gps_cannot(tmp_path: Path) -> None:
    ways, frames, _ = _drive(tmp_path)
    order = np.argsort([np.mean(ways.start[ways.way == w, 1]) for w in range(len(ways.ids))])
    fix_error = np.random.default_rng(11).normal(0.0, 5.0, (len(STREETS_Y), 2))
    # One frame per street, at its true pose (as RTK gives it): its fix is that pose, or a 5 m GPS fix about it.
    at_true = [replace(frames[s * len(FRAMES_X)], pose=_true(s)) for s in range(len(STREETS_Y))]
    precise = fit_jointly([replace(f, gps=f.pose) for f in at_true], ways, pose_sigma=0.05)
    fixes = [(f.pose[0] + e[0], f.pose[1] + e[1], 0.0) for f, e in zip(at_true, fix_error, strict=True)]
    gps = fit_jointly([replace(f, gps=fix) for f, fix in zip(at_true, fixes, strict=True)], ways)
    assert precise.gps_sigma_m == 0.05 and not precise.outliers.any()
    # A single frame on one street: a road 1.2 m off its line, or a fix 1.2 m off the vehicle, unless the pose is known.
    assert precise.ways.applied_offset[order] == pytest.approx(OFFSETS, abs=0.15)
    assert np.abs(gps.ways.applied_offset[order] - OFFSETS).min() > 0.8, gps.ways.applied_offset[order]


def _true(street: int) -> tuple[float, float, float]:
    """The true pose of the first frame on ``street`` (as :func:`_frame` puts it)."""
    return (FRAMES_X[0], STREETS_Y[street] + OFFSETS[street] - HALF_WIDTH / 2, 0.0)
