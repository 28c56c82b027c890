"""TileCache: a drive reuses its tile while it covers the view; on the grid a pose's tile depends on the pose alone."""

from __future__ import annotations

import numpy as np
import pytest

from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.map.tile import MapTile, RoadSegments
from mapval_ros.map.tile_cache import RecentTiles, TileCache

LAT0, LON0 = 49.8728, 8.6512
FRAME = LocalFrame(LAT0, LON0)


class CountingSource:
    """Empty tiles of the radius asked for, each cut recorded; its bbox is 1 km around (LAT0, LON0)."""

    bbox = (LON0 - 0.007, LAT0 - 0.0045, LON0 + 0.007, LAT0 + 0.0045)

    def __init__(self) -> None:
        self.cuts: list[tuple[float, float, float]] = []

    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile:
        self.cuts.append((lat, lon, radius_m))
        empty = np.array([], dtype=object)
        return MapTile(LocalFrame(lat, lon), lat, lon, radius_m, empty, np.arange(0), empty, RoadSegments.empty())


def _at(east_m: float, north_m: float) -> GeoPose:
    lat, lon = FRAME.to_geodetic(east_m, north_m)
    return GeoPose(float(lat), float(lon), 0.0)


def test_a_drive_reuses_its_tile_while_the_view_fits_and_cuts_the_next_around_the_pose():
    source = CountingSource()
    cache = TileCache(source, reach_m=60.0, radius_m=300.0, on_grid=False)
    first = cache.around(_at(0, 0))
    assert cache.around(_at(239, 0)) is first and cache.tile is first  # 239 + 60 <= 300
    second = cache.around(_at(241, 0))
    assert second is not first and cache.loads == 2 == len(source.cuts)
    assert source.cuts[1][:2] == pytest.approx((_at(241, 0).lat, _at(241, 0).lon)) and source.cuts[1][2] == 300.0


def test_a_tile_reaches_twice_the_reach_when_the_radius_asked_is_less():
    assert TileCache(CountingSource(), reach_m=200.0, radius_m=300.0, on_grid=False).radius_m == 400.0


def test_on_the_grid_a_poses_tile_is_its_cells_whatever_came_before():
    source = CountingSource()
    cache = TileCache(source, reach_m=60.0, keep=2)
    assert cache.radius_m == 300.0  # max(300, 60 + 100)
    a = cache.around(_at(10, 10))
    assert cache.around(_at(90, 90)) is a  # the same cell
    b = cache.around(_at(110, 10))  # a's tile covers it, yet the next cell has its own
    assert b is not a and cache.loads == 2
    centres = [FRAME.to_local(lat, lon) for lat, lon, _ in source.cuts]
    # The grid is laid in the frame of the map's box, centred on (LAT0, LON0) here.
    assert np.allclose([(float(x), float(y)) for x, y in centres], [(50, 50), (150, 50)], atol=1e-6)
    assert cache.around(_at(50, 50)) is a and cache.loads == 2  # still held
    cache.around(_at(250, 50))  # a third cell: the least recently used (b) goes
    assert cache.around(_at(50, 50)) is a and cache.loads == 3
    assert cache.around(_at(150, 50)) is not b and cache.loads == 4


def test_recent_tiles_drop_the_least_recently_used():
    held: RecentTiles[str] = RecentTiles(2)
    held.add("a")
    held.add("b")
    held.use("a")
    held.add("c")
    assert list(held) == ["c", "a"] and "b" not in held
    assert held.find(lambda item: item > "a") == "c"
    assert held.find_or_add(lambda item: item == "a", lambda: "made") == "a" and list(held) == ["a", "c"]
    assert held.find_or_add(lambda item: item == "d", lambda: "d") == "d" and list(held) == ["d", "a"]
    with pytest.raises(ValueError, match="at least 1"):
        RecentTiles(0)
