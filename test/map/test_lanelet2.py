"""Lanelet2 HD maps as the road source: recognised, read with the Lanelet2 library, served as the same MapTile.

The real example map's figures are checked against the file read independently
(standard-library XML, shapely, a UTM projection of pyproj's); hand-made maps
have road areas known by hand, and carry the broken input a user's map can.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer

from _lanelet2 import (
    BICYCLE_LANE_AREA_M2,
    CROSSING_WIDTH_M,
    DRIVABLE,
    LANE_WIDTH_M,
    ORIGIN,
    ROAD_LENGTH_M,
    TWO_LANE_AREA_M2,
    rectangle,
    reference_lanelets,
    two_lane_road,
)
from _paths import PROJECT_ROOT
from mapval_ros.cli import main
from mapval_ros.errors import MapError
from mapval_ros.map import IndexRoadSource, LaneletRoadSource, OsmRoadSource, RoadConfig, open_map, write_index
from mapval_ros.map.lanelet_reader import INSTALL_HINT, is_lanelet2_map
from mapval_ros.map.width import WidthSource
from mapval_ros.synth.town import write_town

#: The example map as the issue describes it: 337 road and 8 highway lanelets, about 0.018 km² together.
EXAMPLE_LANELETS = {"road": 337, "highway": 8}


def _utm_area_m2(geometry: shapely.Geometry) -> float:
    """Planar area in UTM zone 32N (Karlsruhe): another way to the area than the reader's geodesic one."""
    utm = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    return shapely.transform(geometry, lambda c: np.column_stack(utm.transform(c[:, 0], c[:, 1]))).area


def test_example_map_is_recognised_and_its_figures_match_the_file_read_independently(lanelet2_map: Path) -> None:
    assert is_lanelet2_map(lanelet2_map)
    reference = reference_lanelets(lanelet2_map)
    drivable = [r for r in reference if r.subtype in DRIVABLE]
    union = shapely.union_all(shapely.make_valid(np.array([r.polygon for r in drivable])))
    with open_map(lanelet2_map) as source:
        assert isinstance(source, LaneletRoadSource)
        stats = source.stats
    assert stats.format == "lanelet2"
    assert stats.road_lanelets == len(drivable) == 345
    assert stats.ways_per_class == EXAMPLE_LANELETS
    assert stats.road_ways == 0 and stats.road_areas == 0
    assert stats.area_km2 == pytest.approx(_utm_area_m2(union) / 1e6, rel=2e-3)
    assert stats.area_km2 == pytest.approx(0.018, abs=0.0005)
    others = [r.subtype for r in reference if r.subtype not in DRIVABLE]
    assert stats.skipped == {f"subtype_{s}": others.count(s) for s in set(others)}
    bounds = shapely.bounds(union)
    assert stats.bbox == pytest.approx(tuple(bounds), abs=1e-6)


def test_example_lanelets_are_the_polygons_between_their_bounds_at_the_nodes_lat_lon(lanelet2_map: Path) -> None:
    """Every lanelet's surface is where the file's lat/lon put it: vertices within 1e-9° (0.1 mm) of the nodes."""
    reference = {r.id: r for r in reference_lanelets(lanelet2_map) if r.subtype in DRIVABLE}
    source = open_map(lanelet2_map)
    roads = source.roads
    assert sorted(roads.way_id.tolist()) == sorted(reference)
    assert roads.classes[0] == "road" and (roads.width_source == WidthSource.BOUNDS).all()
    node_lonlat = np.array(sorted({p for r in reference.values() for p in r.node_lonlat}))
    surfaces = shapely.from_wkb(roads.surface_wkb)
    vertices = np.unique(shapely.get_coordinates(surfaces), axis=0)
    nearest = np.abs(vertices[:, None, :] - node_lonlat[None, :, :]).max(axis=2).min(axis=1)
    exact = nearest < 1e-9
    # make_valid adds the crossing point of the one self-intersecting lanelet's bounds; every other vertex is a node.
    assert (~exact).sum() <= 2 and source.stats.lanelet_polygons_repaired == 1
    for way_id, surface in zip(roads.way_id, surfaces, strict=True):
        expected = shapely.make_valid(reference[int(way_id)].polygon)
        assert _utm_area_m2(shapely.symmetric_difference(surface, expected)) < 1e-4, way_id
    # Each lanelet's centreline (Lanelet2's) runs inside its surface, and its width is the mean between the bounds.
    centre = shapely.linestrings(roads.lonlat, indices=np.repeat(np.arange(len(roads)), roads.lengths))
    inside = shapely.length(shapely.intersection(centre, shapely.buffer(surfaces, 1e-7))) / shapely.length(centre)
    assert (inside > 0.99).all()
    assert 2.0 < np.median(roads.width) < 5.0


def test_tile_is_the_same_kind_of_maptile_with_lanelet_ids_and_classes(lanelet2_map: Path) -> None:
    source = open_map(lanelet2_map)
    lat, lon = 49.0052, 8.4158  # the junction at the map's west end
    tile = source.tile(lat, lon, 150.0)
    assert len(tile) > 20 and set(tile.highway) <= set(EXAMPLE_LANELETS)
    assert set(tile.way_ids.tolist()) <= set(source.roads.way_id.tolist())
    assert len(tile.segments) > len(tile) and (tile.segments.width > 0).all()
    # Segments belong to their lanelet: the middle of each lies in that lanelet's polygon.
    middle = shapely.points(0.5 * (tile.segments.start + tile.segments.end))
    owner = tile.polygons[tile.segments.road]
    assert shapely.covers(shapely.buffer(owner, 0.01), middle).mean() > 0.99
    # The tile's road area is the union of the lanelets in reach, in the tile's own frame.
    reference = [r for r in reference_lanelets(lanelet2_map) if r.subtype in DRIVABLE]
    to_local = tile.frame.to_local
    window = shapely.Point(0.0, 0.0).buffer(100.0)
    expected = shapely.union_all(
        [
            shapely.make_valid(shapely.transform(r.polygon, lambda c: np.column_stack(to_local(c[:, 1], c[:, 0]))))
            for r in reference
        ]
    )
    got = tile.road_area(window)
    assert got.area == pytest.approx(shapely.intersection(expected, window).area, rel=1e-6)


def test_road_index_of_a_lanelet2_map_serves_the_same_tiles(lanelet2_map: Path, tmp_path: Path) -> None:
    source = open_map(lanelet2_map)
    index_path = tmp_path / "lanes.sqlite"
    write_index(source, index_path)
    with open_map(index_path) as index:
        assert isinstance(index, IndexRoadSource)
        assert index.stats.road_lanelets == 345 and index.stats.area_km2 == source.stats.area_km2
        for lat, lon in ((49.0052, 8.4158), (49.0083, 8.4585), (49.0065, 8.4358)):
            a, b = source.tile(lat, lon, 300.0), index.tile(lat, lon, 300.0)
            assert np.array_equal(a.way_ids, b.way_ids) and list(a.highway) == list(b.highway)
            assert all(shapely.equals_exact(p, q, 0.0) for p, q in zip(a.polygons, b.polygons, strict=True))
            assert np.array_equal(a.segments.start, b.segments.start)
            assert np.array_equal(a.segments.width, b.segments.width)
    with pytest.raises(MapError, match="built from a Lanelet2 map, not an OpenStreetMap file"):
        open_map(index_path, map_format="osm")
    assert isinstance(open_map(index_path, map_format="lanelet2"), IndexRoadSource)


def test_map_info_reports_road_lanelets_and_the_area_of_their_union(lanelet2_map: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "map", "info", str(lanelet2_map), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["road_lanelets"] == 345 and info["ways_per_class"] == EXAMPLE_LANELETS
    assert info["area_km2"] == pytest.approx(0.018, abs=0.0005)
    text = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "map", "info", str(lanelet2_map)],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    assert "road lanelets   345 (road 337, highway 8)" in text
    assert f"area            {info['area_km2']:.4f} km2 (union of the road lanelets)" in text


def test_hand_made_map_road_area_and_widths_are_what_was_drawn(tmp_path: Path, lanelet2_library: None) -> None:
    road = two_lane_road()
    path = road.map.write(tmp_path / "road.osm")
    source = open_map(path)
    assert isinstance(source, LaneletRoadSource)
    stats = source.stats
    assert stats.road_lanelets == 3 and stats.ways_per_class == {"road": 3}
    assert stats.skipped == {"subtype_bicycle_lane": 1} and stats.lanelet_reader_errors == 0
    assert stats.area_km2 * 1e6 == pytest.approx(TWO_LANE_AREA_M2, rel=1e-4)
    width = dict(zip(source.roads.way_id.tolist(), source.roads.width, strict=True))
    assert width[road.east] == pytest.approx(LANE_WIDTH_M, abs=1e-3)
    assert width[road.west] == pytest.approx(LANE_WIDTH_M, abs=1e-3)
    assert width[road.crossing] == pytest.approx(CROSSING_WIDTH_M, abs=1e-3)
    tile = source.tile(*ORIGIN, 500.0)
    polygon = dict(zip(tile.way_ids.tolist(), tile.polygons, strict=True))
    assert shapely.symmetric_difference(polygon[road.east], rectangle(0, 0, ROAD_LENGTH_M, LANE_WIDTH_M)).area < 1e-3
    assert shapely.symmetric_difference(polygon[road.west], rectangle(0, -LANE_WIDTH_M, ROAD_LENGTH_M, 0)).area < 1e-3
    assert tile.road_area().area == pytest.approx(TWO_LANE_AREA_M2, rel=1e-6)
    # The eastbound lane's centreline runs along y = 1.75 from x = 0 to 200, whichever way its bounds were drawn.
    seg = tile.segments.subset(np.flatnonzero(tile.way_ids[tile.segments.road] == road.east))
    assert np.allclose(np.concatenate([seg.start[:, 1], seg.end[:, 1]]), 0.5 * LANE_WIDTH_M, atol=1e-3)
    assert seg.length.sum() == pytest.approx(ROAD_LENGTH_M, abs=1e-3)
    # A tile far from the road holds nothing of it; one just in reach of the crossing's far end holds the crossing.
    assert len(source.tile(ORIGIN[0] + 0.01, ORIGIN[1], 100.0)) == 0
    near_end = tile.frame.to_geodetic(100.0, 20.0 + 30.0)
    assert source.tile(float(near_end[0]), float(near_end[1]), 31.0).way_ids.tolist() == [road.crossing]


def test_drivable_subtypes_are_configurable(tmp_path: Path, lanelet2_library: None) -> None:
    path = two_lane_road().map.write(tmp_path / "road.osm")
    default = RoadConfig.default()
    assert default.lanelet_subtypes == DRIVABLE
    with_bikes = replace(default, lanelet_subtypes=(*DRIVABLE, "bicycle_lane"))
    stats = open_map(path, with_bikes).stats
    assert stats.road_lanelets == 4 and stats.ways_per_class == {"road": 3, "bicycle_lane": 1}
    assert stats.area_km2 * 1e6 == pytest.approx(TWO_LANE_AREA_M2 + BICYCLE_LANE_AREA_M2, rel=1e-4)
    only_bikes = replace(default, lanelet_subtypes=("bicycle_lane",))
    assert open_map(path, only_bikes).stats.road_lanelets == 1
    bad = tmp_path / "roads.yaml"
    text = PROJECT_ROOT.joinpath("config", "roads.yaml").read_text()
    bad.write_text(
        text.replace(
            "lanelet_subtypes: [road, highway, bus_lane, play_street, emergency_lane]", "lanelet_subtypes: road"
        )
    )
    with pytest.raises(Exception, match="lanelet_subtypes must be a non-empty list"):
        RoadConfig.load(bad)


def test_positions_are_the_nodes_lat_lon_not_their_local_x_y(tmp_path: Path, lanelet2_library: None) -> None:
    """Autoware's local_x/local_y tags are metres from an origin the file does not hold: lat/lon is the truth."""
    road = two_lane_road()
    for node, (x, y) in road.map.nodes.items():
        road.map.node_tags[node] = {"local_x": f"{x + 137.0:.3f}", "local_y": f"{y - 42.0:.3f}", "ele": "112.5"}
    tile = open_map(road.map.write(tmp_path / "tagged.osm")).tile(*ORIGIN, 500.0)
    assert tile.road_area().area == pytest.approx(TWO_LANE_AREA_M2, rel=1e-6)
    east = tile.polygons[tile.way_ids.tolist().index(road.east)]
    assert shapely.symmetric_difference(east, rectangle(0, 0, ROAD_LENGTH_M, LANE_WIDTH_M)).area < 1e-3


def test_josm_quoting_attribute_order_and_deleted_objects(tmp_path: Path, lanelet2_library: None) -> None:
    road = two_lane_road()
    path = road.map.write(tmp_path / "double.osm", quote='"', tag_order="vk")
    assert is_lanelet2_map(path) and open_map(path).stats.road_lanelets == 3
    road.map.relation_attrs[road.crossing] = {"action": "delete"}
    stats = open_map(road.map.write(tmp_path / "deleted.osm")).stats
    assert stats.road_lanelets == 2
    assert stats.area_km2 * 1e6 == pytest.approx(ROAD_LENGTH_M * 2 * LANE_WIDTH_M, rel=1e-4)


def test_plain_osm_files_are_not_taken_for_lanelet2(tmp_path: Path, osm_dir: Path) -> None:
    town = write_town(tmp_path / "town.osm")
    assert not is_lanelet2_map(town) and isinstance(open_map(town), OsmRoadSource)
    hbf = osm_dir / "darmstadt-hbf.osm"
    if hbf.is_file():
        assert not is_lanelet2_map(hbf)
    assert not is_lanelet2_map(osm_dir / "darmstadt-luisenplatz.osm.pbf")


def test_explicit_map_format(tmp_path: Path, lanelet2_library: None) -> None:
    path = two_lane_road().map.write(tmp_path / "road.osm")
    assert isinstance(open_map(path, map_format="lanelet2"), LaneletRoadSource)
    with pytest.raises(MapError, match="no roads of the configured classes"):
        open_map(path, map_format="osm")
    town = write_town(tmp_path / "town.osm")
    with pytest.raises(MapError, match=r"no lanelets of the drivable subtypes \(road, highway.*no lanelets at all"):
        open_map(town, map_format="lanelet2")
    with pytest.raises(MapError, match="map format 'lanelet'"):
        open_map(path, map_format="lanelet")


def test_broken_lanelets_are_left_out_and_counted(tmp_path: Path, lanelet2_library: None) -> None:
    road = two_lane_road()
    m = road.map
    # A lanelet whose right bound is a way the file lacks; one through a node without lat/lon; one without subtype.
    left = m.line([(0.0, 30.0), (50.0, 30.0)])
    m.lanelet(left, 999_999)
    no_position = m.line([(0.0, 40.0), (50.0, 40.0)])
    m.node_attrs[m.ways[no_position][1]] = {"lat": None, "lon": None}
    m.lanelet(m.line([(0.0, 43.0), (50.0, 43.0)]), no_position)
    m.lanelet(m.line([(0.0, 50.0), (50.0, 50.0)]), m.line([(0.0, 47.0), (50.0, 47.0)]), subtype=None)
    # A bow tie: the bounds cross halfway, the polygon is made valid (two triangles, 2 x 25 m x 3 m / 2).
    m.lanelet(m.line([(0.0, 60.0), (50.0, 63.0)]), m.line([(0.0, 63.0), (50.0, 60.0)]))
    stats = open_map(m.write(tmp_path / "broken.osm")).stats
    assert stats.road_lanelets == 4
    assert stats.skipped == {
        "subtype_bicycle_lane": 1,
        "lanelet_without_bounds": 1,
        "lanelet_with_unlocated_nodes": 1,
        "lanelet_without_subtype": 1,
    }
    assert stats.lanelet_reader_errors >= 1 and stats.lanelet_polygons_repaired == 1
    assert stats.area_km2 * 1e6 == pytest.approx(TWO_LANE_AREA_M2 + 75.0, rel=1e-3)


def test_unreadable_lanelet2_files_are_one_line_errors(tmp_path: Path, lanelet2_library: None) -> None:
    text = two_lane_road().map.xml()
    truncated = tmp_path / "truncated.osm"
    truncated.write_text(text[:-40])
    with pytest.raises(MapError, match="not a readable Lanelet2 map"):
        open_map(truncated)
    # Cut before its first lanelet, the file is no longer recognisable as Lanelet2; it is a broken OSM file then.
    cut = tmp_path / "cut.osm"
    cut.write_text(text[: text.index("<relation")])
    with pytest.raises(MapError, match="not a readable OSM file"):
        open_map(cut)
    empty = tmp_path / "empty.osm"
    empty.write_text("")
    with pytest.raises(MapError, match="file is empty"):
        open_map(empty, map_format="lanelet2")
    upper = tmp_path / "ROAD.OSM"
    upper.write_text(text)
    with pytest.raises(MapError, match=r"reads maps from files named \*\.osm"):
        open_map(upper)
    gz = tmp_path / "road.osm.gz"
    gz.write_bytes(b"\x1f\x8b")
    with pytest.raises(MapError, match=r"files named \*\.osm"):
        open_map(gz, map_format="lanelet2")
    only_bikes = two_lane_road()
    for _rid, (_members, tags) in only_bikes.map.relations.items():
        tags["subtype"] = "walkway"
    with pytest.raises(MapError, match="no lanelets of the drivable subtypes.*subtype_walkway 4"):
        open_map(only_bikes.map.write(tmp_path / "walkways.osm"))
    code = main(["map", "info", str(truncated)])
    assert code == 2


def test_a_lanelet2_map_without_the_library_says_how_to_install_it(tmp_path: Path) -> None:
    """The lanelet2 package hidden (as if not installed): one line, exit 2, the pip command."""
    path = two_lane_road().map.write(tmp_path / "road.osm")
    hide = "import sys; sys.modules['lanelet2'] = None; from mapval_ros.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run(
        [sys.executable, "-c", hide, "map", "info", str(path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.splitlines() == [
        f"mapval map: error: {path}: is a Lanelet2 map; reading it needs the lanelet2 package: {INSTALL_HINT}"
    ]
    # An OSM map opens without it.
    town = write_town(tmp_path / "town.osm")
    done = subprocess.run(
        [sys.executable, "-c", hide, "map", "info", str(town)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
