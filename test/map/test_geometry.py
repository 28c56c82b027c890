"""Map geometry on small hand-written OSM files: conventions, areas, caps and joins, cut ways, exclusions."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from pyproj import Geod

from _osm import LAT0, LAT1, LON, north_south, write_osm
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map

GEOD = Geod(ellps="WGS84")


def test_north_south_road_lies_on_the_local_y_axis(tmp_path):
    source = open_map(north_south(tmp_path))
    tile = source.tile(0.5 * (LAT0 + LAT1), LON, 2000.0)
    seg = tile.segments
    assert len(seg) == 10
    assert np.abs(seg.start[:, 0]).max() < 0.01 and np.abs(seg.end[:, 0]).max() < 0.01
    assert np.allclose(seg.yaw, np.pi / 2)  # drawn from south to north: ENU yaw +90 deg
    # The y extent is the meridian arc between the two latitudes.
    _, _, arc = GEOD.inv(LON, LAT0, LON, LAT1)
    assert seg.end[-1, 1] - seg.start[0, 1] == pytest.approx(arc, abs=0.01)


def test_eight_metre_road_has_eight_metres_times_length_area(tmp_path):
    source = open_map(north_south(tmp_path, width="8 m"))
    tile = source.tile(0.5 * (LAT0 + LAT1), LON, 2000.0)
    _, _, length = GEOD.inv(LON, LAT0, LON, LAT1)
    assert tile.road_area().area == pytest.approx(8.0 * length, rel=0.01)
    assert source.stats.area_km2 * 1e6 == pytest.approx(8.0 * length, rel=0.01)
    assert source.stats.length_km * 1000 == pytest.approx(length, rel=1e-6)
    # Flat caps: the road ends at its end nodes (no round overshoot at a dead end).
    minx, miny, maxx, maxy = tile.road_area().bounds
    assert (minx, maxx) == (pytest.approx(-4.0, abs=1e-6), pytest.approx(4.0, abs=1e-6))
    assert miny == pytest.approx(tile.segments.start[0, 1], abs=1e-6)
    assert maxy == pytest.approx(tile.segments.end[-1, 1], abs=1e-6)


def test_junctions_leave_no_gap(tmp_path):
    # A north-south primary and a residential street meeting it at 30 degrees, ending on it (a T junction),
    # plus the primary split into two ways at a bend.
    d = 0.0005
    nodes = {1: (49.870, LON), 2: (49.871, LON), 3: (49.872, LON + d), 4: (49.871 - d * 0.5, LON - d * 1.3)}
    ways = [
        (1, [1, 2], {"highway": "primary", "width": "10"}),
        (2, [2, 3], {"highway": "primary", "width": "10"}),
        (3, [4, 2], {"highway": "residential", "width": "6"}),
    ]
    tile = open_map(write_osm(tmp_path / "t.osm", nodes, ways)).tile(49.871, LON, 500.0)
    junction = shapely.Point(tile.to_local(49.871, LON))
    disc = junction.buffer(5.0, quad_segs=64)
    uncovered = disc.difference(tile.road_area()).area
    assert uncovered < 1e-3 * disc.area
    # The dead end of the side street (node 4) stays flat: nothing beyond it along the street.
    end = np.array(tile.to_local(nodes[4][0], nodes[4][1]))
    away = end - np.array(junction.coords[0])
    away /= np.hypot(*away)
    side = tile.polygons[list(tile.way_ids).index(3)]
    beyond = max(float(np.dot(np.array(p) - end, away)) for p in side.exterior.coords)
    assert beyond < 1e-6


def test_roundabout_is_a_ring_without_spikes(tmp_path):
    # A closed 16-node roundabout of radius ~20 m, 6 m wide, with one street leaving it.
    frame = LocalFrame(LAT0, LON)
    angle = np.linspace(0.0, 2 * np.pi, 17)[:-1]
    lat, lon = frame.to_geodetic(20.0 * np.cos(angle), 20.0 * np.sin(angle))
    nodes = {i + 1: (float(a), float(o)) for i, (a, o) in enumerate(zip(lat, lon, strict=True))}
    far_lat, far_lon = frame.to_geodetic(0.0, 80.0)
    nodes[99] = (float(far_lat), float(far_lon))
    ways = [
        (1, list(range(1, 17)) + [1], {"highway": "primary", "junction": "roundabout", "width": "6"}),
        (2, [5, 99], {"highway": "residential", "width": "5"}),
    ]
    tile = open_map(write_osm(tmp_path / "r.osm", nodes, ways)).tile(LAT0, LON, 300.0)
    ring = tile.polygons[list(tile.way_ids).index(1)]
    assert len(shapely.get_parts(ring)) == 1 and shapely.get_num_interior_rings(ring) == 1
    radius = np.hypot(*shapely.get_coordinates(ring).T)
    assert radius.max() <= 23.0 + 1e-6 and radius.min() >= 17.0 * np.cos(np.pi / 16) - 1e-6
    assert ring.area == pytest.approx(np.pi * (23.0**2 - 17.0**2), rel=0.03)


def test_ways_with_missing_nodes_are_cut_into_pieces(tmp_path):
    nodes = {i: (LAT0 + 0.0005 * i, LON) for i in (1, 2, 4, 5, 6)}  # node 3 is outside the extract
    ways = [
        (10, [1, 2, 3, 4, 5, 6], {"highway": "tertiary"}),
        (11, [7, 8, 9], {"highway": "tertiary"}),  # no node has a location
        (12, [1, 2], {"highway": "service"}),
    ]
    source = open_map(write_osm(tmp_path / "cut.osm", nodes, ways))
    stats = source.stats
    assert stats.road_ways == 2 and stats.road_pieces == 3
    assert stats.ways_cut_at_missing_nodes == 2
    assert stats.skipped["no_node_locations"] == 1
    tile = source.tile(LAT0, LON, 1000.0)
    assert sorted(tile.way_ids.tolist()) == [10, 10, 12]
    lengths = sorted(np.bincount(tile.segments.road, tile.segments.length).round(1))
    step = GEOD.inv(LON, LAT0, LON, LAT0 + 0.0005)[2]
    assert lengths == pytest.approx([step, step, 2 * step], abs=0.1)


def test_area_highway_polygons_from_ways_and_relations(tmp_path):
    d = 0.0002
    nodes = {
        1: (LAT0, LON),
        2: (LAT0, LON + d),
        3: (LAT0 + d, LON + d),
        4: (LAT0 + d, LON),
        5: (LAT0 + 2 * d, LON),
        6: (LAT0 + 2 * d, LON + d),
        7: (LAT0 + 3 * d, LON + d),
        8: (LAT0 + 3 * d, LON),
        9: (LAT0 + 4 * d, LON),
        10: (LAT0 + 4 * d, LON + d),
        11: (LAT0 + 5 * d, LON + d),
        12: (LAT0 + 5 * d, LON),
    }
    ways = [
        (1, [1, 2, 3, 4, 1], {"area:highway": "primary"}),
        (2, [5, 6, 7, 8, 5], {}),
        (3, [9, 10, 11, 12, 9], {"area:highway": "footway"}),
        (4, [1, 4, 5, 8], {"highway": "primary"}),
    ]
    relations = [(50, [(2, "outer")], {"type": "multipolygon", "area:highway": "secondary"})]
    source = open_map(write_osm(tmp_path / "a.osm", nodes, ways, relations))
    assert source.stats.road_areas == 2 and source.stats.areas_per_class == {"primary": 1, "secondary": 1}
    tile = source.tile(LAT0, LON, 500.0)
    assert sorted(tile.way_ids.tolist()) == [-50, 1, 4]
    square = GEOD.geometry_area_perimeter(shapely.box(LON, LAT0, LON + d, LAT0 + d))[0]
    for way_id in (1, -50):
        polygon = tile.polygons[list(tile.way_ids).index(way_id)]
        assert polygon.area == pytest.approx(abs(square), rel=1e-3)
    assert tile.highway[list(tile.way_ids).index(-50)] == "secondary"


def test_tunnels_negative_layers_and_non_roads_are_left_out(tmp_path):
    nodes = {1: (LAT0, LON), 2: (LAT0 + 0.001, LON)}
    ways = [
        (1, [1, 2], {"highway": "primary", "tunnel": "yes"}),
        (2, [1, 2], {"highway": "primary", "layer": "-1"}),
        (3, [1, 2], {"highway": "footway"}),
        (4, [1, 2], {"highway": "pedestrian"}),
        (5, [1, 2], {"highway": "service", "tunnel": "building_passage"}),
        (6, [1, 2], {"highway": "secondary", "layer": "1", "bridge": "yes"}),
        (7, [1, 2], {"highway": "busway", "covered": "yes"}),
    ]
    source = open_map(write_osm(tmp_path / "x.osm", nodes, ways))
    assert sorted(source.tile(LAT0, LON, 300.0).way_ids.tolist()) == [5, 6, 7]
    assert source.stats.skipped == {"tunnel": 1, "negative_layer": 1, "not_a_road_class": 2}


def test_tile_keeps_only_roads_within_the_radius(tmp_path):
    source = open_map(north_south(tmp_path))
    # A centre 100 m east of the road (8 m wide): the road area is 96 m away.
    lat = 0.5 * (LAT0 + LAT1)
    _, lon_100m = LocalFrame(lat, LON).to_geodetic(100.0, 0.0)
    lon_100m = float(lon_100m)
    assert len(source.tile(lat, lon_100m, 97.0)) == 1
    assert len(source.tile(lat, lon_100m, 95.0)) == 0
    tile = source.tile(lat, lon_100m, 97.0)
    assert tile.covers(lat, lon_100m, 50.0) and not tile.covers(lat, lon_100m, 98.0)
