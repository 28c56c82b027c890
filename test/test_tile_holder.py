"""TileHolder: never blocks a frame, prefetches before the vehicle leaves the tile, reports why there is no tile."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import shapely

from mapval_ros.errors import MapError
from mapval_ros.geo import LocalFrame
from mapval_ros.map.tile import MapTile, RoadSegments
from mapval_ros.tile_holder import TileHolder, TileState

LAT0, LON0 = 49.8728, 8.6512
METRE_LAT = 1.0 / 111_200.0  # degrees of latitude per metre, near enough for test positions


class GatedSource:
    """A road source whose tile loads wait for a gate, to show that lookups never wait with them."""

    def __init__(self, empty_beyond_m: float = 1e9) -> None:
        self.gate = threading.Event()
        self.gate.set()
        self.calls: list[tuple[float, float]] = []
        self.empty_beyond_m = empty_beyond_m

    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile:
        self.gate.wait()
        self.calls.append((lat, lon))
        frame = LocalFrame(lat, lon)
        north_m = (lat - LAT0) / METRE_LAT
        if north_m > self.empty_beyond_m:
            polygons = np.array([], dtype=object)
        else:
            polygons = np.array([shapely.box(-4, -radius_m, 4, radius_m)], dtype=object)
        n = len(polygons)
        return MapTile(frame, lat, lon, radius_m, polygons, np.arange(n), np.array(["residential"] * n, dtype=object),
                       RoadSegments.empty())


def wait_for(predicate, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return False


def test_first_lookup_starts_a_load_and_does_not_wait() -> None:
    source = GatedSource()
    source.gate.clear()
    holder = TileHolder(lambda: source, tile_radius_m=300, view_radius_m=60, prefetch_m=100)
    start = time.perf_counter()
    first = holder.lookup(LAT0, LON0)
    assert time.perf_counter() - start < 0.05
    assert first.state == TileState.LOADING and first.tile is None and "map tile loading" in first.reason
    source.gate.set()
    assert wait_for(lambda: holder.lookup(LAT0, LON0).state == TileState.READY)
    holder.close()


def test_tile_is_replaced_before_the_vehicle_leaves_it() -> None:
    source = GatedSource()
    holder = TileHolder(lambda: source, tile_radius_m=300, view_radius_m=60, prefetch_m=100)
    holder.lookup(LAT0, LON0)
    assert holder.wait_idle(5)
    first = holder.tile
    # drive north 1 km in 5 m steps; every frame must get a tile, none may wait for a load
    source.gate.clear()
    blocked_steps = 0
    for step in range(200):
        lat = LAT0 + step * 5 * METRE_LAT
        found = holder.lookup(lat, LON0)
        if found.state != TileState.READY:
            blocked_steps += 1
        if source.gate.is_set() is False and holder._pending is not None:
            source.gate.set()  # the load finishes while the vehicle keeps driving
            wait_for(lambda: holder._pending is None)
            source.gate.clear()
    source.gate.set()
    assert blocked_steps == 0
    assert holder.loads >= 4
    assert holder.tile is not first
    holder.close()


def test_old_tile_is_used_while_it_covers_the_view_then_loading() -> None:
    source = GatedSource()
    holder = TileHolder(lambda: source, tile_radius_m=300, view_radius_m=60, prefetch_m=100)
    holder.lookup(LAT0, LON0)
    assert holder.wait_idle(5)
    source.gate.clear()
    # 150 m north: inside the prefetch band, the old tile still covers the view; a load starts
    near = holder.lookup(LAT0 + 150 * METRE_LAT, LON0)
    assert near.state == TileState.READY and holder._pending is not None
    # 260 m north: the old tile no longer covers the view and the load is still running
    far = holder.lookup(LAT0 + 260 * METRE_LAT, LON0)
    assert far.state == TileState.LOADING and far.reason == "map tile loading"
    source.gate.set()
    holder.close()


def test_no_map_and_no_coverage_reasons() -> None:
    def broken():
        raise MapError("cannot read /nope.osm: No such file or directory")

    holder = TileHolder(broken, tile_radius_m=300, view_radius_m=60, prefetch_m=100)
    assert holder.wait_idle(5)
    found = holder.lookup(LAT0, LON0)
    assert found.state == TileState.NO_MAP and found.reason.startswith("no map: cannot read /nope.osm")
    holder.close()

    source = GatedSource(empty_beyond_m=500)
    holder = TileHolder(lambda: source, tile_radius_m=300, view_radius_m=60, prefetch_m=100, retry_s=60)
    lat = LAT0 + 1000 * METRE_LAT
    holder.lookup(lat, LON0)
    assert holder.wait_idle(5)
    found = holder.lookup(lat, LON0)
    assert found.state == TileState.NO_COVERAGE and "no roads within 300 m" in found.reason
    # failures are not retried on every frame
    for _ in range(10):
        holder.lookup(lat, LON0)
    assert holder.wait_idle(5) and len(source.calls) == 1
    holder.close()


def test_radii_must_leave_room_for_prefetch() -> None:
    with pytest.raises(ValueError):
        TileHolder(GatedSource, tile_radius_m=100, view_radius_m=60, prefetch_m=50)
