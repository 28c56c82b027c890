"""The study's tiles: the reach and a grid cell around each cell's centre, and the same numbers as a larger tile's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mapval_ros.geo import GeoPose
from mapval_ros.localize.corrected import CorrectedPoses
from mapval_ros.map import open_map
from mapval_ros.map.tile_cache import GRID_CELL_M, TILE_RADIUS_M, TileCache
from mapval_ros.study.tiles import snapped_tiles
from mapval_ros.validation.attribution import RoadAttributor
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.fov import FovRasterizer


def test_a_study_tile_is_no_larger_than_its_reach_needs_and_rasterises_as_a_drives_tile(osm_dir: Path) -> None:
    source = open_map(osm_dir / "darmstadt-komponistenviertel.osm.pbf")
    grid = BevGrid()
    reach = CorrectedPoses.reach_m(grid, 15.0)
    study, drive = snapped_tiles(source, reach), TileCache(source, reach)
    assert study.radius_m == reach + GRID_CELL_M < drive.radius_m == TILE_RADIUS_M
    min_lon, min_lat, max_lon, max_lat = source.bbox
    rng = np.random.default_rng(3)
    compared = 0
    for lat, lon, yaw in zip(
        rng.uniform(min_lat, max_lat, 30),
        rng.uniform(min_lon, max_lon, 30),
        rng.uniform(-math.pi, math.pi, 30),
        strict=True,
    ):
        pose = GeoPose(float(lat), float(lon), float(yaw))
        small, large = study.around(pose), drive.around(pose)
        assert small.covers(pose.lat, pose.lon, reach) and len(small) <= len(large)
        (x, y), (lx, ly) = (t.frame.point_to_local(pose.lat, pose.lon) for t in (small, large))
        assert (x, y) == (lx, ly)  # both centred on the pose's cell
        rasters = [FovRasterizer(grid).rasterize_local(t, x, y, yaw) for t in (small, large)]
        assert np.array_equal(*rasters)
        views = [RoadAttributor(grid).view(t, x, y, yaw) for t in (small, large)]
        found = [v.near() > 0 for v in views]
        assert np.array_equal(*found)
        named = [
            t.way_ids[v.raster.order[v.near()[f].astype(np.intp) - 1]]
            for t, v, f in zip((small, large), views, found, strict=True)
        ]
        assert np.array_equal(*named)
        compared += int(rasters[0].any())
    assert compared >= 10  # many poses see a road
