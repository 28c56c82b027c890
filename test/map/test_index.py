"""The SQLite road index: same tiles as the source file, and clear errors for a bad or outdated index."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest
import shapely

from mapval_ros.errors import MapError
from mapval_ros.map import IndexRoadSource, RoadConfig, open_map, write_index
from mapval_ros.map.index import SCHEMA_VERSION


def assert_same_tile(a, b):
    assert len(a) == len(b)
    assert np.array_equal(a.way_ids, b.way_ids)
    assert list(a.highway) == list(b.highway)
    assert all(shapely.equals_exact(a.polygons, b.polygons, 0.0))
    for field in ("start", "end", "width", "road"):
        assert np.array_equal(getattr(a.segments, field), getattr(b.segments, field))


@pytest.fixture(scope="module")
def berlin(osm_dir, tmp_path_factory):
    source = open_map(osm_dir / "berlin-miraustr.osm.pbf")
    path = tmp_path_factory.mktemp("index") / "berlin.roads.sqlite"
    write_index(source, path)
    return source, path


def test_index_tile_equals_file_tile(berlin):
    source, path = berlin
    index = open_map(path)
    assert isinstance(index, IndexRoadSource)
    min_lon, min_lat, max_lon, max_lat = source.bbox
    rng = np.random.default_rng(3)
    centres = list(
        zip(
            rng.uniform(min_lat, max_lat, 12),
            rng.uniform(min_lon, max_lon, 12),
            rng.uniform(30.0, 800.0, 12),
            strict=True,
        )
    )
    # One tile on the extract's area:highway polygon, so areas are compared too.
    area_lon, area_lat = shapely.from_wkb(source.roads.area_wkb[0]).representative_point().coords[0]
    centres.append((area_lat, area_lon, 100.0))
    sizes = []
    for lat, lon, radius in centres:
        a, b = source.tile(lat, lon, radius), index.tile(lat, lon, radius)
        assert_same_tile(a, b)
        sizes.append(len(a))
    assert max(sizes) > 50
    assert any(w < 0 or w in set(source.roads.area_id.tolist()) for w in source.tile(area_lat, area_lon, 100.0).way_ids)
    index.close()


def test_index_keeps_stats_and_tiles_of_other_extracts(osm_dir, tmp_path):
    # Luisenplatz has bus ways and squares; frankfurt has long motorways and links.
    for name in ("darmstadt-luisenplatz.osm.pbf", "frankfurt-kreuz.osm.pbf"):
        source = open_map(osm_dir / name)
        write_index(source, tmp_path / f"{name}.sqlite")
        with open_map(tmp_path / f"{name}.sqlite") as index:
            assert index.stats.road_ways == source.stats.road_ways
            assert index.stats.length_km == source.stats.length_km
            assert index.bbox == source.bbox
            lon, lat = source.roads.lonlat[len(source.roads.lonlat) // 2]
            assert_same_tile(source.tile(lat, lon, 400.0), index.tile(lat, lon, 400.0))


def test_index_from_an_older_schema_is_refused(berlin, tmp_path):
    _, path = berlin
    old = tmp_path / "old.sqlite"
    old.write_bytes(path.read_bytes())
    with sqlite3.connect(old) as con:
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION - 1}")
    with pytest.raises(MapError, match="schema version.*rebuild"):
        open_map(old)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "not_ours"])
def test_broken_index_raises_map_error(berlin, tmp_path, damage):
    _, path = berlin
    bad = tmp_path / "bad.sqlite"
    if damage == "truncated":
        bad.write_bytes(path.read_bytes()[:8192])
    elif damage == "garbage":
        bad.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 64)
    else:
        with sqlite3.connect(bad) as con:
            con.execute("CREATE TABLE t(x)")
    with pytest.raises(MapError):
        open_map(bad).tile(52.58, 13.31, 200.0)


def test_index_with_another_config_is_refused(berlin):
    _, path = berlin
    default = RoadConfig.default()
    other = RoadConfig.from_dict({**default.__dict__, "lane_width_m": 3.5})
    with pytest.raises(MapError, match="different road configuration"):
        open_map(path, other)
    open_map(path, default).close()


def test_index_tiles_from_several_threads(berlin):
    from concurrent.futures import ThreadPoolExecutor

    source, path = berlin
    min_lon, min_lat, max_lon, max_lat = source.bbox
    rng = np.random.default_rng(11)
    centres = list(zip(rng.uniform(min_lat, max_lat, 16), rng.uniform(min_lon, max_lon, 16), strict=True))
    with open_map(path) as index, ThreadPoolExecutor(4) as pool:
        tiles = list(pool.map(lambda c: index.tile(c[0], c[1], 300.0), centres))
    for (lat, lon), tile in zip(centres, tiles, strict=True):
        assert_same_tile(source.tile(lat, lon, 300.0), tile)
