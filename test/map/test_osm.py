"""The map layer on the real OSM extracts in ../shared/data/osm."""

from __future__ import annotations

import shutil
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import osmium
import pytest
import shapely

from mapval_ros.errors import MapError
from mapval_ros.map import RoadConfig, open_map

EXTRACTS = [
    "berlin-miraustr.osm.pbf",
    "darmstadt-bismarckstr.osm.pbf",
    "darmstadt-hbf.osm",
    "darmstadt-komponistenviertel.osm.pbf",
    "darmstadt-luisenplatz.osm.pbf",
    "frankfurt-kreuz.osm.pbf",
    "hamburg-hafen.osm.pbf",
]


class PlainCount(osmium.SimpleHandler):
    """An independent count: ways of the road classes, no tunnel, not below ground, with two located nodes."""

    def __init__(self, classes: tuple[str, ...]) -> None:
        super().__init__()
        self.classes = set(classes)
        self.per_class: Counter = Counter()
        self.width_tags: dict[int, str] = {}

    def way(self, w: osmium.osm.Way) -> None:
        tags = dict(w.tags)
        highway = tags.get("highway")
        if highway not in self.classes or tags.get("tunnel", "no") not in ("no", "building_passage"):
            return
        if tags.get("layer", "0").lstrip("-").isdigit() and int(tags.get("layer", "0")) < 0:
            return
        if tags.get("area") == "yes" and w.nodes[0].ref == w.nodes[-1].ref:
            return
        located = [n for n in w.nodes if n.location.valid()]
        if len({(n.lon, n.lat) for n in located}) < 2:
            return
        self.per_class[highway] += 1
        if "width" in tags:
            self.width_tags[w.id] = tags["width"]


@pytest.fixture(scope="module")
def config() -> RoadConfig:
    return RoadConfig.default()


@pytest.mark.parametrize("name", EXTRACTS)
def test_road_counts_agree_with_a_plain_osmium_pass(osm_dir, config, name):
    plain = PlainCount(config.road_classes)
    plain.apply_file(str(osm_dir / name), locations=True)
    source = open_map(osm_dir / name)
    assert source.stats.road_ways == sum(plain.per_class.values()) > 0
    assert source.stats.ways_per_class == dict(plain.per_class)
    assert len(np.unique(source.roads.way_id)) == source.stats.road_ways


def test_a_way_with_a_width_tag_gets_that_width(osm_dir, config):
    path = osm_dir / "darmstadt-komponistenviertel.osm.pbf"
    plain = PlainCount(config.road_classes)
    plain.apply_file(str(path), locations=True)
    numeric = {w: float(v) for w, v in plain.width_tags.items() if v.replace(".", "", 1).isdigit() and float(v) >= 2.0}
    assert len(numeric) >= 10
    source = open_map(path)
    roads = source.roads
    for way_id, width in numeric.items():
        assert roads.width[roads.way_id == way_id].tolist() == [width]
    # ... and the tile's segments and polygon carry it.
    way_id, width = max(numeric.items(), key=lambda kv: kv[1])
    piece = int(np.flatnonzero(roads.way_id == way_id)[0])
    lon, lat = roads.lonlat[roads.offsets[piece]]
    tile = source.tile(lat, lon, 300.0)
    road = list(tile.way_ids).index(way_id)
    assert np.all(tile.segments.width[tile.segments.road == road] == width)
    length = tile.segments.length[tile.segments.road == road].sum()
    assert shapely.area(tile.polygons[road]) == pytest.approx(width * length, rel=0.15)


def test_motorway_is_wider_than_a_residential_street(osm_dir):
    kreuz = open_map(osm_dir / "frankfurt-kreuz.osm.pbf").roads
    komponisten = open_map(osm_dir / "darmstadt-komponistenviertel.osm.pbf").roads
    motorway = kreuz.width[kreuz.highway == kreuz.classes.index("motorway")]
    residential = komponisten.width[komponisten.highway == komponisten.classes.index("residential")]
    assert len(motorway) and len(residential)
    assert motorway.min() > residential.max()


def test_tunnels_are_not_in_the_map(osm_dir):
    tunnels = set()

    class Tunnels(osmium.SimpleHandler):
        def way(self, w):
            if w.tags.get("tunnel", "no") not in ("no", "building_passage") and "highway" in w.tags:
                tunnels.add(w.id)

    Tunnels().apply_file(str(osm_dir / "frankfurt-kreuz.osm.pbf"))
    source = open_map(osm_dir / "frankfurt-kreuz.osm.pbf")
    assert len(tunnels) > 10
    assert not tunnels & set(source.roads.way_id.tolist())


def test_formats_give_the_same_roads(osm_dir, tmp_path):
    import bz2
    import gzip

    xml = (osm_dir / "darmstadt-hbf.osm").read_bytes()
    (tmp_path / "hbf.osm.gz").write_bytes(gzip.compress(xml))
    (tmp_path / "hbf.osm.bz2").write_bytes(bz2.compress(xml))
    reference = open_map(osm_dir / "darmstadt-hbf.osm").roads
    for name in ("hbf.osm.gz", "hbf.osm.bz2"):
        roads = open_map(tmp_path / name).roads
        assert np.array_equal(roads.way_id, reference.way_id) and np.array_equal(roads.lonlat, reference.lonlat)


def test_tiles_from_several_threads_equal_serial_tiles(osm_dir):
    source = open_map(osm_dir / "berlin-miraustr.osm.pbf")
    min_lon, min_lat, max_lon, max_lat = source.bbox
    rng = np.random.default_rng(7)
    centres = list(zip(rng.uniform(min_lat, max_lat, 16), rng.uniform(min_lon, max_lon, 16), strict=True))
    serial = [source.tile(lat, lon, 250.0) for lat, lon in centres]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda c: source.tile(c[0], c[1], 250.0), centres))
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a.way_ids, b.way_ids)
        assert all(shapely.equals_exact(a.polygons, b.polygons, 0.0))


@pytest.mark.parametrize("damage", ["empty", "truncated", "corrupt", "roadless", "missing", "unknown_suffix"])
def test_bad_files_raise_map_error(osm_dir, tmp_path, damage):
    good = osm_dir / "darmstadt-bismarckstr.osm.pbf"
    path = tmp_path / "bad.osm.pbf"
    if damage == "empty":
        path.write_bytes(b"")
    elif damage == "truncated":
        path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif damage == "corrupt":
        data = bytearray(good.read_bytes())
        data[100:4000] = bytes(np.random.default_rng(1).integers(0, 256, 3900, dtype=np.uint8))
        path.write_bytes(bytes(data))
    elif damage == "roadless":
        path = tmp_path / "roadless.osm"
        path.write_text(
            '<?xml version="1.0"?><osm version="0.6"><node id="1" lat="49.0" lon="8.0"/>'
            '<node id="2" lat="49.1" lon="8.0"/><way id="3"><nd ref="1"/><nd ref="2"/>'
            '<tag k="highway" v="footway"/></way></osm>'
        )
    elif damage == "unknown_suffix":
        path = tmp_path / "map.txt"
        shutil.copy(good, path)
    else:
        path = tmp_path / "nowhere.osm.pbf"
    with pytest.raises(MapError) as err:
        open_map(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
