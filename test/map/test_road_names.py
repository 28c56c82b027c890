"""Road names (the ``name`` tag, else ``ref``) are kept from the map file to the tile, by every source."""

from __future__ import annotations

from pathlib import Path

from _lanelet2 import two_lane_road
from _osm import write_osm
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map, write_index

LAT, LON = 49.8728, 8.6512


def _named_roads(path: Path) -> Path:
    """Four parallel east-west ways 20 m apart (named, ref only, both, neither) and a named road area."""
    frame = LocalFrame(LAT, LON)
    points = [(-100.0, y) for y in (0.0, 20.0, 40.0, 60.0)] + [(100.0, y) for y in (0.0, 20.0, 40.0, 60.0)]
    points += [(-10.0, 80.0), (10.0, 80.0), (10.0, 95.0), (-10.0, 95.0)]
    lats, lons = frame.to_geodetic(*zip(*points, strict=True))
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lats, lons, strict=True))}
    ways = [
        (11, [1, 5], {"highway": "residential", "name": "Wilhelminenstraße"}),
        (12, [2, 6], {"highway": "primary", "ref": "B 26"}),
        (13, [3, 7], {"highway": "primary", "name": "Rheinstraße", "ref": "B 26"}),
        (14, [4, 8], {"highway": "service"}),
        (15, [9, 10, 11, 12, 9], {"area:highway": "residential", "name": "Luisenplatz"}),
    ]
    return write_osm(path, nodes, ways)


def test_osm_ways_and_areas_keep_their_name_or_ref_in_file_and_index_tiles(tmp_path: Path) -> None:
    osm = _named_roads(tmp_path / "named.osm")
    source = open_map(osm)
    write_index(source, tmp_path / "named.sqlite")
    expected = {11: "Wilhelminenstraße", 12: "B 26", 13: "Rheinstraße", 14: "", 15: "Luisenplatz"}
    for tile in (source.tile(LAT, LON, 300.0), open_map(tmp_path / "named.sqlite").tile(LAT, LON, 300.0)):
        assert dict(zip(tile.way_ids.tolist(), tile.names.tolist(), strict=True)) == expected


def test_lanelets_are_named_by_their_name_attribute_where_they_have_one(tmp_path: Path, lanelet2_library: None) -> None:
    road = two_lane_road()
    road.map.relations[road.east][1]["name"] = "Kaiserstraße"
    road.map.relations[road.crossing][1]["ref"] = "L 605"
    source = open_map(road.map.write(tmp_path / "named.osm"))
    lat, lon = LocalFrame(49.0, 8.4).to_geodetic(100.0, 0.0)
    tile = source.tile(float(lat), float(lon), 150.0)
    assert dict(zip(tile.way_ids.tolist(), tile.names.tolist(), strict=True)) == {
        road.east: "Kaiserstraße",
        road.west: "",
        road.crossing: "L 605",
    }
