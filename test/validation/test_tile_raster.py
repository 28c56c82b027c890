"""The attribution's tile raster against the exact per-pose raster: equal on the tile's cells, elsewhere apart only
beside road edges; REP-103 headings; views anywhere on the tile."""

from __future__ import annotations

import gc
import math
import weakref
from pathlib import Path

import numpy as np
import pytest
import shapely
import shapely.affinity

from _scenes import make_tile, vehicle_to_local
from mapval_ros.map import open_map
from mapval_ros.validation.attribution import RoadAttributor
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.fov import FovRasterizer

GRID = BevGrid()
#: How far from a road edge (m) a cell centre may be where the tile raster and the exact raster disagree: the
#: nearest tile cell centre is at most half a cell away along each axis.
EDGE_M = math.sqrt(2) / 2 * GRID.cell + 1e-9
POLYGONS = [
    shapely.box(-3.5, -200, 3.5, 200),  # N-S road
    shapely.LineString([(-200, 30), (200, 55)]).buffer(4.0),  # a slanted crossing road
    shapely.Point(10, 20).buffer(12.0).difference(shapely.Point(10, 20).buffer(6.0)),  # ring road with a hole
    shapely.MultiPolygon([shapely.box(20, 0, 25, 10), shapely.box(-30, 10, -20, 12)]),
]


def _tile_road(attributor: RoadAttributor, tile, x: float, y: float, yaw: float) -> np.ndarray:
    """The cells the tile raster puts in a road at the pose."""
    return (attributor.view(tile, x, y, yaw).ranks_at(np.arange(GRID.rows * GRID.cols)) != 0).reshape(GRID.shape)


def _apart_only_at_edges(tile, x: float, y: float, yaw: float, edges: shapely.Geometry) -> tuple[int, int]:
    """Cells where the tile raster and the exact raster differ (all within EDGE_M of an edge), and exact road cells."""
    exact = FovRasterizer(GRID).rasterize_local(tile, x, y, yaw)
    differ = _tile_road(RoadAttributor(GRID), tile, x, y, yaw) != exact
    cx, cy = GRID.centres()
    lx, ly = vehicle_to_local(cx[differ], cy[differ], x, y, yaw)
    assert (shapely.distance(edges, shapely.points(lx, ly)) <= EDGE_M).all()
    return int(differ.sum()), int(exact.sum())


def test_at_any_pose_the_tile_raster_differs_from_the_exact_raster_only_beside_road_edges() -> None:
    tile = make_tile(POLYGONS)
    edges = shapely.union_all(POLYGONS).boundary
    rng = np.random.default_rng(11)
    differ = road = 0
    for _ in range(40):
        d, r = _apart_only_at_edges(tile, *rng.uniform(-15, 15, 2), rng.uniform(-math.pi, math.pi), edges)
        differ, road = differ + d, road + r
    assert 0 < differ < 0.05 * road  # a few edge cells (the bound is what matters), and not none by chance


def test_on_a_real_map_the_tile_raster_differs_only_beside_road_edges(osm_dir: Path) -> None:
    tile = open_map(osm_dir / "darmstadt-luisenplatz.osm.pbf").tile(49.8728, 8.6512, 300.0)
    edges = shapely.union_all(tile.polygons).boundary
    seg = tile.segments
    rng = np.random.default_rng(3)
    differ = road = 0
    for i in rng.choice(len(seg), 30, replace=False):
        x, y = (float(v) for v in 0.5 * (seg.start[i] + seg.end[i]))
        d, r = _apart_only_at_edges(tile, x, y, float(seg.yaw[i] + rng.uniform(-0.5, 0.5)), edges)
        differ, road = differ + d, road + r
    assert differ < 0.05 * road


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi, -math.pi / 2])
def test_a_grid_on_the_tile_cells_heading_along_an_axis_is_the_exact_raster(yaw: float) -> None:
    # REP-103 yaw: 0 east, π/2 north; the ring road and the crossing road are not symmetric about the pose.
    # The roads moved 5 cm off the cell centres (odd tenths of a metre), where either raster may say either.
    tile = make_tile([shapely.affinity.translate(p, 0.05, 0.05) for p in POLYGONS])
    for x, y in ((0.0, 0.0), (4.2, -7.6), (-13.0, 21.4)):
        exact = FovRasterizer(GRID).rasterize_local(tile, x, y, yaw)
        assert exact.any()
        assert np.array_equal(_tile_road(RoadAttributor(GRID), tile, x, y, yaw), exact)


def test_views_far_apart_grow_the_raster_and_a_view_too_far_from_the_rest_is_refused() -> None:
    tile = make_tile([shapely.box(-3.5, -2000, 3.5, 2000), shapely.box(-2000, 997, 2000, 1003)])
    attributor = RoadAttributor(GRID)
    for x, y, yaw in ((0.0, 0.0, 1.0), (0.3, 980.0, 0.2), (0.0, -900.0, -2.0), (-700.0, 990.0, 0.0), (0.0, 0.0, 2.0)):
        exact = FovRasterizer(GRID).rasterize_local(tile, x, y, yaw)
        differ = np.count_nonzero(_tile_road(attributor, tile, x, y, yaw) != exact)
        assert exact.any() and differ < 0.05 * exact.sum()
    with pytest.raises(ValueError, match="is the pose on this tile"):
        attributor.view(tile, 0.0, 9000.0, 0.0)


def test_a_drive_through_many_tiles_keeps_only_the_last_tiles_rasters() -> None:
    # A raster holds its tile: the rasters must be let go by count, or a node driving on keeps every tile it met.
    attributor = RoadAttributor(GRID)
    first = make_tile(POLYGONS)
    attributor.view(first, 0.0, 0.0, 1.0)
    gone = weakref.ref(first)
    del first
    for _ in range(9):  # more tiles than a node holds
        attributor.view(make_tile(POLYGONS), 0.0, 0.0, 1.0)
    gc.collect()
    assert gone() is None


def test_a_turned_view_fills_the_blocks_it_reaches_not_every_block_of_its_box() -> None:
    # Worked by hand: 256-cell blocks of 0.2 m are 51.2 m squares from the local origin. At (50, 50) heading
    # north-east the grid's near edge (5 m ahead, 36 m wide) runs from (40.8, 66.3) to (66.3, 40.8) in local
    # metres, on x + y = 107.1: the block [0, 51.2]² (x + y ≤ 103.2 with the 0.4 m pad) is in the view's box,
    # but the view does not reach it. The three blocks east and north of it it does.
    tile = make_tile(POLYGONS)
    x, y, yaw = 50.0, 50.0, math.pi / 4
    view = RoadAttributor(GRID).view(tile, x, y, yaw)
    raster = view.raster
    assert raster.span == pytest.approx(51.2)
    filled = {
        ((raster.first[0] + c) * raster.span, (raster.first[1] - r - 1) * raster.span)
        for r, c in np.argwhere(raster.filled).tolist()
    }
    assert filled == {(51.2, 0.0), (0.0, 51.2), (51.2, 51.2)}  # (west, south) of each filled block

    # What the view reads is what it reads on a raster with its whole box filled.
    primed = RoadAttributor(GRID)
    primed.rasters.raster(tile).ensure([0.5, 51.0, 51.0, 0.5], [0.5, 0.5, 51.0, 51.0])  # the block left out above
    whole = primed.view(tile, x, y, yaw)
    assert whole.raster.filled.sum() == 4
    cells = np.arange(GRID.rows * GRID.cols)
    assert np.array_equal(view.ranks_at(cells), whole.ranks_at(cells))
    assert np.array_equal(view.near(), whole.near())
