"""Map field of view: exact cell-centre raster, sub-cell placement, headings, unions and holes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from _scenes import make_tile, pose_at, vehicle_to_local
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.fov import FovRasterizer, road_rings, scanline_crossings, stacked_crossings


def _brute_force(grid: BevGrid, area: shapely.Geometry, px: float, py: float, yaw: float) -> np.ndarray:
    x, y = grid.centres()
    lx, ly = vehicle_to_local(x, y, px, py, yaw)
    return shapely.contains_xy(area, lx, ly)


def test_raster_equals_cell_centre_test_at_random_poses() -> None:
    rng = np.random.default_rng(7)
    grid = BevGrid()
    polygons = [
        shapely.box(-3.5, -200, 3.5, 200),  # N-S road
        shapely.LineString([(-200, 30), (200, 55)]).buffer(4.0),  # a slanted crossing road
        shapely.Point(10, 20).buffer(12.0).difference(shapely.Point(10, 20).buffer(6.0)),  # ring road
        shapely.MultiPolygon([shapely.box(20, 0, 25, 10), shapely.box(-30, 10, -20, 12)]),
    ]
    union = shapely.union_all(polygons)
    tile = make_tile(polygons)
    raster = FovRasterizer(grid)
    for _ in range(20):
        px, py, yaw = rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(-math.pi, math.pi)
        got = raster.rasterize_local(tile, px, py, yaw)
        want = _brute_force(grid, union, px, py, yaw)
        assert got.shape == grid.shape and got.dtype == bool
        # Only cell centres lying exactly on an edge may differ.
        assert np.count_nonzero(got != want) <= 2


def test_sub_cell_shift_moves_the_edge_continuously() -> None:
    grid = BevGrid(5.0, 40.0, 18.0, 0.2)
    raster = FovRasterizer(grid)
    rings = road_rings([shapely.box(-3.5, -100, 3.5, 100)])
    widths = []
    for dx in np.linspace(0.0, 0.2, 11):  # vehicle heading north, sliding east by a cell in 2 cm steps
        road = raster.rasterize_rings(rings, dx, 0.0, math.pi / 2)
        widths.append(road.sum(axis=1).mean() * grid.cell)
    # Each raster is within one cell of 7 m and the average over sub-cell offsets is exact.
    assert all(abs(w - 7.0) <= grid.cell for w in widths)
    assert np.mean(widths[:-1]) == pytest.approx(7.0, abs=0.02)
    # A slanted road's area is right to well under a cell per edge.
    slanted = road_rings([shapely.LineString([(-50, -38.7), (50, 38.7)]).buffer(3.0, cap_style="flat")])
    area = raster.rasterize_rings(slanted, 0.0, -15.0, math.pi / 2).sum() * grid.cell_area
    true_area = shapely.intersection(
        shapely.LineString([(-50, -38.7), (50, 38.7)]).buffer(3.0, cap_style="flat"),
        raster.footprint(0.0, -15.0, math.pi / 2),
    ).area
    assert area == pytest.approx(true_area, rel=0.01)


def test_heading_north_sees_road_ahead_heading_east_sees_it_crossing() -> None:
    grid = BevGrid()
    tile = make_tile([shapely.box(-3.6, -300, 3.6, 300)])  # a north-south road, 7.2 m wide, through the centre
    raster = FovRasterizer(grid)
    ahead = raster.rasterize(tile, pose_at(tile, 0.0, 0.0, math.pi / 2))
    x, y = grid.centres()
    assert np.all(ahead == (np.abs(y) < 3.6))
    # 20 m west of the road, heading east: it crosses the view 16.4–23.6 m ahead.
    crossing = raster.rasterize(tile, pose_at(tile, -20.0, 0.0, 0.0))
    assert np.all(crossing == ((x > 16.4) & (x < 23.6)))
    # Heading west from the same spot, the road is behind: nothing to see.
    assert not raster.rasterize(tile, pose_at(tile, -20.0, 0.0, math.pi)).any()


def test_empty_and_reused_output() -> None:
    grid = BevGrid(5, 10, 2, 0.5)
    raster = FovRasterizer(grid)
    out = np.ones(grid.shape, dtype=bool)
    assert raster.rasterize_local(make_tile([shapely.box(500, 500, 510, 510)], radius=800.0), 0, 0, 0, out) is out
    assert not out.any()
    assert len(road_rings(np.array([], dtype=object))) == 0


def test_crossings_with_a_margin_are_those_of_the_grid_inside_it() -> None:
    grid, margin = BevGrid(), 20
    polygons = [shapely.LineString([(-200, 30), (200, 55)]).buffer(4.0), shapely.Point(10, 20).buffer(12.0)]
    rings = road_rings(np.array(polygons, dtype=object))
    raster = FovRasterizer(grid)
    for x, y, yaw in [(0.0, 0.0, math.pi / 2), (3.3, -7.1, 0.4), (-12.0, 30.0, 2.9)]:
        grown = scanline_crossings(grid, rings, x, y, yaw, margin)
        assert grown is not None and ((grown.row < margin) | (grown.row >= grid.rows + margin)).any()  # beyond it
        assert np.array_equal(
            raster.rasterize_crossings(grown, margin=margin), raster.rasterize_rings(rings, x, y, yaw)
        )


def test_rasters_at_several_poses_at_once_are_each_poses_own() -> None:
    """The dense search's headings in one fill: each pose's raster is the one of its own call, bit for bit,
    a pose that sees no road among them included; the stacked crossings are each pose's own, shifted."""
    grid, margin = BevGrid(), 4
    polygons = [shapely.LineString([(-200, 30), (200, 55)]).buffer(4.0), shapely.Point(10, 20).buffer(12.0)]
    rings = road_rings(np.array(polygons, dtype=object))
    raster = FovRasterizer(grid)
    poses = [(0.0, 0.0, math.pi / 2), (3.3, -7.1, 0.4), (500.0, 500.0, 0.0), (-12.0, 30.0, 2.9)]
    stacked = raster.rasterize_poses(rings, poses)
    assert (
        stacked.shape == (len(poses), *grid.shape)
        and not stacked[2].any()
        and stacked[[0, 1, 3]].any(axis=(1, 2)).all()
    )
    for pose, got in zip(poses, stacked, strict=True):
        assert np.array_equal(got, raster.rasterize_rings(rings, *pose))
    together = stacked_crossings(grid, rings, poses, margin)
    assert together is not None
    height = grid.rows + 2 * margin
    for i, pose in enumerate(poses):
        alone = scanline_crossings(grid, rings, *pose, margin)
        mine = together.row // height == i
        if alone is None:
            assert not mine.any()
            continue
        for name in ("first", "weight", "edge"):
            assert np.array_equal(getattr(together, name)[mine], getattr(alone, name))
        assert np.array_equal(together.row[mine] - i * height, alone.row)


def test_the_same_tile_and_pose_again_is_a_copy_of_the_last_raster(monkeypatch) -> None:
    """A study frame's dice at its corrected pose and its validation there fill the map once; any other pose, or
    another tile at the same pose, is filled anew."""
    from mapval_ros.validation import fov

    grid = BevGrid()
    polygons = [shapely.box(-3.5, -200, 3.5, 200), shapely.LineString([(-200, 30), (200, 55)]).buffer(4.0)]
    tile, other = make_tile(polygons), make_tile([shapely.box(-2.5, -200, 4.5, 200)])
    raster = FovRasterizer(grid)
    fills: list[float] = []
    crossings = fov.scanline_crossings
    monkeypatch.setattr(fov, "scanline_crossings", lambda g, r, x, *a: fills.append(x) or crossings(g, r, x, *a))
    first = raster.rasterize_local(tile, 1.0, 2.0, 1.5)
    first_kept = first.copy()
    first[:] = False  # the caller's array is its own
    out = np.ones(grid.shape, dtype=bool)
    again = raster.rasterize_local(tile, 1.0, 2.0, 1.5, out)
    assert again is out and np.array_equal(again, first_kept) and again.any() and len(fills) == 1
    assert np.array_equal(raster.rasterize_local(tile, 1.0, 2.0, 1.5), first_kept) and len(fills) == 1
    moved = raster.rasterize_local(tile, 1.5, 2.0, 1.5)
    assert len(fills) == 2 and not np.array_equal(moved, first_kept)
    assert not np.array_equal(raster.rasterize_local(other, 1.5, 2.0, 1.5), moved) and len(fills) == 3
