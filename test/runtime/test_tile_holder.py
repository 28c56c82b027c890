"""TileHolder: every frame gets a tile covering its view (from memory, cut on the spot, or waited for, bounded),
tiles are cut ahead of need, and the reasons when the map has none."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import shapely

from _waiting import TIMEOUT_S, ShiftedClock, wait_until
from mapval_ros.errors import MapError
from mapval_ros.geo import LocalFrame
from mapval_ros.map.tile import MapTile, RoadSegments
from mapval_ros.map.tile_cache import TileGrid
from mapval_ros.runtime import tile_holder
from mapval_ros.runtime.tile_holder import TileHolder, TileState

LAT0, LON0 = 49.8728, 8.6512
METRE_LAT = 1.0 / 111_200.0  # degrees of latitude per metre, near enough for test positions


class GatedSource:
    """A road source whose cuts wait for a gate (to hold a cut "running"), recording who asked where; its box is
    centred on (LAT0, LON0), so the grid's cells there are 100 m squares from (LAT0, LON0) east and north."""

    bbox = (LON0 - 0.01, LAT0 - 0.01, LON0 + 0.01, LAT0 + 0.01)

    def __init__(self, empty_beyond_m: float = 1e9, fail_beyond_m: float = 1e9, road_east_m: float = 0.0) -> None:
        self.gate = threading.Event()
        self.gate.set()
        self.calls: list[tuple[float, float, str]] = []
        self.started = threading.Event()
        self.empty_beyond_m = empty_beyond_m
        self.fail_beyond_m = fail_beyond_m
        self.road_east_m = road_east_m  # a north-south road this far east of every tile centre

    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile:
        self.calls.append((lat, lon, threading.current_thread().name))
        self.started.set()
        self.gate.wait()
        north_m = (lat - LAT0) / METRE_LAT
        if north_m > 2 * self.fail_beyond_m:
            raise RuntimeError("GEOS said no")
        if north_m > self.fail_beyond_m:
            raise MapError("road index query failed: disk I/O error")
        if north_m > self.empty_beyond_m or self.road_east_m - 4 > radius_m:
            polygons = np.array([], dtype=object)
        else:
            polygons = np.array(
                [shapely.box(self.road_east_m - 4, -radius_m, self.road_east_m + 4, radius_m)], dtype=object
            )
        n = len(polygons)
        return MapTile(
            LocalFrame(lat, lon),
            lat,
            lon,
            radius_m,
            polygons,
            np.arange(n),
            np.array(["residential"] * n, dtype=object),
            RoadSegments.empty(),
        )


def north(metres: float) -> tuple[float, float]:
    return LAT0 + metres * METRE_LAT, LON0


GRID = TileGrid(GatedSource.bbox)
#: The radius of a cell's tile: the view (60 m) from anywhere in the 100 m cell.
CELL_TILE_M = 160


def centre_of(metres_north: float) -> tuple[float, float]:
    """The centre of the cell that holds the point ``metres_north`` of (LAT0, LON0): where its tile is cut."""
    return GRID.centre(GRID.cell(*north(metres_north)))


def holder_of(source, **kwargs) -> TileHolder:
    opener = source if callable(source) else (lambda: source)
    return TileHolder(opener, tile_radius_m=300, reach_m=60, prefetch_m=100, **kwargs)


def test_a_frame_without_a_tile_in_memory_gets_its_own_at_once() -> None:
    source = GatedSource()
    holder = holder_of(source)
    found = holder.tile_for(*north(0), wait_s=5.0)
    assert found.state == TileState.READY and found.tile.covers(*north(0), 60) and found.wait_s > 0
    # it was cut on the frame's own thread, not queued behind anything, at its cell's centre
    assert source.calls == [(*centre_of(0), threading.current_thread().name)] and found.tile.radius_m == CELL_TILE_M
    assert (holder.loads, holder.waits) == (1, 1)
    assert found.tile.covers(*north(99.9), 60)  # the reach from anywhere in the cell
    again = holder.tile_for(*north(8), wait_s=5.0)
    assert again.tile is found.tile and again.wait_s == 0.0 and holder.waits == 1
    holder.close()


def test_a_frame_waits_for_the_map_to_open_bounded() -> None:
    opened = threading.Event()
    source = GatedSource()

    def slow_open():
        opened.wait()
        return source

    holder = holder_of(slow_open)
    found = holder.tile_for(*north(0), wait_s=0.1)
    assert found.state == TileState.LOADING and found.wait_s >= 0.1  # the map never opens: the wait ends at its bound
    assert found.reason == "map tile not ready after 0.1 s (tile_wait_s): the map file is still opening"
    results = []
    frame = threading.Thread(target=lambda: results.append(holder.tile_for(*north(0), wait_s=TIMEOUT_S)))
    frame.start()
    wait_until(lambda: holder.waits == 2, "the frame to wait for the map")
    opened.set()
    frame.join(TIMEOUT_S)
    assert results[0].state == TileState.READY and 0.0 < results[0].wait_s < TIMEOUT_S
    assert holder.waits == 2 and holder.wait_seconds >= results[0].wait_s
    holder.close()


def test_a_frame_waits_for_the_cut_already_running_instead_of_cutting_twice() -> None:
    source = GatedSource()
    holder = holder_of(source)
    assert holder.wait_idle(5)
    source.gate.clear()
    holder.prefetch(*north(0))  # the fix came first: the loader thread starts this frame's tile
    assert source.started.wait(5)
    results = []
    frame = threading.Thread(target=lambda: results.append(holder.tile_for(*north(5), wait_s=TIMEOUT_S)))
    frame.start()
    wait_until(lambda: holder.waits == 1, "the frame to ask for its tile")
    assert not results, "the frame waits for the running cut"
    source.gate.set()
    frame.join(TIMEOUT_S)
    assert results[0].state == TileState.READY and results[0].wait_s > 0
    assert len(source.calls) == 1 and source.calls[0][2] == "mapval-tile"
    holder.close()


def test_the_wait_for_a_running_cut_is_bounded() -> None:
    source = GatedSource()
    holder = holder_of(source)
    assert holder.wait_idle(5)
    source.gate.clear()
    holder.prefetch(*north(0))
    assert source.started.wait(5)
    found = holder.tile_for(*north(0), wait_s=0.05)
    assert found.state == TileState.LOADING
    assert found.reason == "map tile not ready after 0.05 s (tile_wait_s): its tile is still being cut"
    source.gate.set()
    holder.close()


def test_a_prefetched_tile_is_in_memory_when_its_frame_comes() -> None:
    source = GatedSource()
    holder = holder_of(source)
    holder.prefetch(*north(0))
    assert holder.wait_idle(5)
    found = holder.tile_for(*north(0), wait_s=5.0)
    assert found.state == TileState.READY and found.wait_s == 0.0 and holder.waits == 0
    holder.close()


def test_drive_the_next_tile_is_cut_before_the_vehicle_leaves_the_old_one() -> None:
    source = GatedSource()
    holder = holder_of(source)
    used = []
    for step in range(200):  # 1 km north in 5 m steps; each fix arrives, then (a little later) its frame
        position = north(5.0 * step)
        holder.prefetch(*position)
        assert holder.wait_idle(5)
        found = holder.tile_for(*position, wait_s=5.0)
        assert found.state == TileState.READY and found.tile.covers(*position, 60)
        used.append(found.tile)
    assert holder.waits == 0 and all(call[2] == "mapval-tile" for call in source.calls)
    # each frame on its cell's tile (ten 100 m cells), each cut ahead, before the drive came to its cell
    assert [(t.center_lat, t.center_lon) for t in dict.fromkeys(used)] == [centre_of(100 * i) for i in range(10)]
    assert all(t.radius_m == CELL_TILE_M for t in used) and holder.loads == len(source.calls) >= 10
    holder.close()


def test_a_frames_tile_is_its_cells_whatever_came_before() -> None:
    driven, jumped = holder_of(GatedSource()), holder_of(GatedSource())
    for step in range(40):  # one drives there from 200 m south; the other's first fix is there
        driven.prefetch(*north(5.0 * step - 200))
        assert driven.wait_idle(5)
    jumped.prefetch(*north(-5))
    for holder in (driven, jumped):
        tile = holder.tile_for(*north(-5), wait_s=5.0).tile
        assert (tile.center_lat, tile.center_lon) == centre_of(-5)  # the same local frame: the same numbers
        holder.close()


def test_replay_frames_far_apart_each_find_their_tile_while_earlier_ones_keep_theirs() -> None:
    source = GatedSource()
    holder = holder_of(source)
    places = [north(d) for d in (0.0, 700.0, 1400.0, 2100.0, 2800.0)]
    for place in places:  # five fixes arrive before the first of their frames is validated
        holder.prefetch(*place)
        assert holder.wait_idle(5)
    for place in places:
        found = holder.tile_for(*place, wait_s=5.0)
        assert found.state == TileState.READY and found.wait_s == 0.0 and found.tile.covers(*place, 60)
        assert found.tile.radius_m == CELL_TILE_M, "a jump prefetches its own cell, nothing ahead"
    assert holder.waits == 0 and len(source.calls) == 5
    holder.close()


def test_no_map_and_no_coverage_reasons_and_no_cut_on_every_frame(monkeypatch) -> None:
    def broken():
        raise MapError("cannot read /nope.osm: No such file or directory")

    holder = holder_of(broken)
    assert holder.wait_idle(5)
    found = holder.tile_for(*north(0), wait_s=5.0)
    assert found.state == TileState.NO_MAP and found.reason.startswith("no map: cannot read /nope.osm")
    assert holder.map_error.startswith("cannot read /nope.osm")
    holder.close()

    clock = ShiftedClock(monkeypatch, tile_holder)
    source = GatedSource(empty_beyond_m=500, fail_beyond_m=5000)
    holder = holder_of(source, retry_s=60.0)
    found = holder.tile_for(*north(1000), wait_s=5.0)
    # no road in the view's tile, nor in the full 300 m one cut then to tell
    assert found.state == TileState.NO_COVERAGE and "no roads within 300 m" in found.reason
    assert len(source.calls) == 2
    for _ in range(10):  # the map does not change: the empty tile answers the next frames there
        assert holder.tile_for(*north(1010), wait_s=5.0).state == TileState.NO_COVERAGE
    assert len(source.calls) == 2
    failed = holder.tile_for(*north(6000), wait_s=5.0)
    assert failed.state == TileState.NO_COVERAGE and "disk I/O error" in failed.reason
    holder.tile_for(*north(6000), wait_s=5.0)
    assert len(source.calls) == 3, "a failed cut is not tried again on every frame"
    clock.advance(60.0)
    holder.tile_for(*north(6000), wait_s=5.0)
    assert len(source.calls) == 4, "but again after retry_s"
    # an unexpected error in a cut is a reason too, and the cut does not stay "running"
    odd = holder.tile_for(*north(20000), wait_s=5.0)
    assert odd.state == TileState.NO_COVERAGE and odd.reason.endswith("failed: RuntimeError: GEOS said no")
    holder.prefetch(*north(30000))
    assert holder.wait_idle(5)
    assert holder.tile_for(*north(30000), wait_s=5.0).reason.endswith("GEOS said no")
    holder.close()


def test_a_place_without_a_road_in_view_is_validated_on_the_full_tile() -> None:
    source = GatedSource(road_east_m=200.0)  # no road in the cell's 160 m tile, one in the 300 m tile
    holder = holder_of(source)
    found = holder.tile_for(*north(0), wait_s=5.0)
    assert found.state == TileState.READY and found.tile.radius_m == 300 and len(found.tile) == 1
    holder.close()


def test_the_reach_and_the_prefetch_must_be_distances() -> None:
    for reach, prefetch in ((0.0, 50.0), (60.0, -1.0)):
        with pytest.raises(ValueError):
            TileHolder(GatedSource, tile_radius_m=300, reach_m=reach, prefetch_m=prefetch)
