"""Maps users really have: openstreetmap.org exports (out of id order) and JOSM files, from the real extracts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _osm import write_cgimap_export, write_josm_file, write_osm
from mapval_ros.cli import main
from mapval_ros.map import open_map
from mapval_ros.map.osm_rewrite import scan_xml

EXTRACTS = ["darmstadt-komponistenviertel.osm.pbf", "hamburg-hafen.osm.pbf"]
SAME = (
    "road_ways",
    "road_pieces",
    "road_areas",
    "length_km",
    "area_km2",
    "bbox",
    "ways_per_class",
    "areas_per_class",
    "ways_with_width_tag",
    "ways_with_lanes",
    "ways_cut_at_missing_nodes",
)


def _same_roads(a, b) -> None:
    for key in SAME:
        assert getattr(a.stats, key) == getattr(b.stats, key), key
    # The same pieces: compare the vertices of every piece, whatever its id.

    def pieces(s) -> list[bytes]:
        return sorted(
            s.roads.lonlat[s.roads.offsets[i] : s.roads.offsets[i + 1]].tobytes() for i in range(len(s.roads))
        )

    assert pieces(a) == pieces(b)


@pytest.mark.parametrize("name", EXTRACTS)
def test_an_export_out_of_id_order_reads_as_the_sorted_file(osm_dir, tmp_path, name):
    export = write_cgimap_export(osm_dir / name, tmp_path / "export.osm", seed=3)
    assert scan_xml(export).out_of_order
    sorted_source, export_source = open_map(osm_dir / name), open_map(export)
    _same_roads(export_source, sorted_source)
    assert export_source.stats.read_through_sorted_copy and not sorted_source.stats.read_through_sorted_copy
    assert np.array_equal(np.sort(export_source.roads.way_id), np.sort(sorted_source.roads.way_id))


@pytest.mark.parametrize("name", EXTRACTS)
def test_a_josm_file_reads_as_the_sorted_file_without_its_deleted_objects(osm_dir, tmp_path, name):
    josm, deleted_ways = write_josm_file(osm_dir / name, tmp_path / "edited.osm", seed=5)
    scan = scan_xml(josm)
    assert scan.negative_ids and sum(1 for kind, _ in scan.deleted if kind == "w") == deleted_ways > 0
    source, reference = open_map(josm), open_map(osm_dir / name)
    _same_roads(source, reference)
    stats = source.stats
    assert stats.deleted_objects_left_out == len(scan.deleted) and stats.new_objects_renumbered > 0
    assert stats.duplicate_ids == 0
    assert (source.roads.way_id > 0).all()


def test_every_map_command_reads_the_export_and_the_josm_file(osm_dir, tmp_path, capsys):
    name = "darmstadt-komponistenviertel.osm.pbf"
    assert main(["map", "info", "--json", str(osm_dir / name)]) == 0
    reference = json.loads(capsys.readouterr().out)
    export = write_cgimap_export(osm_dir / name, tmp_path / "export.osm")
    josm, _ = write_josm_file(osm_dir / name, tmp_path / "edited.osm")
    lon, lat = open_map(osm_dir / name).roads.lonlat[0]
    for path in (export, josm):
        index = tmp_path / f"{path.stem}.roads.sqlite"
        assert main(["map", "index", str(path), "-o", str(index)]) == 0
        capsys.readouterr()
        for target in (path, index):
            assert main(["map", "info", "--json", str(target)]) == 0
            info = json.loads(capsys.readouterr().out)
            assert {k: info[k] for k in ("road_ways", "length_km", "bbox")} == {
                k: reference[k] for k in ("road_ways", "length_km", "bbox")
            }
            assert (
                main(
                    ["map", "render", str(target), "--lat", str(lat), "--lon", str(lon), "-o", str(tmp_path / "r.png")]
                )
                == 0
            )
            capsys.readouterr()


def test_the_real_josm_file_of_lanelet2_has_its_deleted_way_found(shared_data):
    path = shared_data / "lanelet2" / "mapping_example.osm"
    if not path.is_file():
        pytest.skip(f"no {path}")
    scan = scan_xml(path)
    assert scan.deleted == {("w", 44218)}  # JOSM wrote it with action='delete' (and no nodes left)
    assert not scan.negative_ids and scan.duplicates == 0


def test_a_repeated_node_keeps_its_first_location_and_is_counted(tmp_path):
    path = tmp_path / "repeated.osm"
    path.write_text(
        '<?xml version="1.0"?><osm version="0.6">'
        '<node id="1" lat="50.0" lon="8.0"/><node id="2" lat="50.001" lon="8.0"/>'
        '<node id="2" lat="51.0" lon="9.0"/>'
        '<way id="3"><nd ref="1"/><nd ref="2"/><tag k="highway" v="residential"/></way></osm>'
    )
    source = open_map(path)
    assert source.stats.duplicate_ids == 1
    assert source.roads.lonlat.tolist() == [[8.0, 50.0], [8.0, 50.001]]


def test_a_road_way_twice_in_a_pbf_is_read_once(osm_dir, tmp_path):
    import osmium

    path = tmp_path / "twice.osm.pbf"
    with osmium.SimpleWriter(str(path)) as writer:
        for obj in osmium.FileProcessor(str(osm_dir / "darmstadt-luisenplatz.osm.pbf")):
            writer.add(obj)
            if obj.is_way() and "highway" in obj.tags:
                writer.add(obj)
    source, reference = open_map(path), open_map(osm_dir / "darmstadt-luisenplatz.osm.pbf")
    _same_roads(source, reference)
    assert source.stats.duplicate_ids > 0


@pytest.mark.parametrize("tagged_nodes", [True, False], ids=["with highway nodes", "untagged nodes only"])
def test_a_pbf_with_its_nodes_after_its_ways_reads_as_the_sorted_file(osm_dir, tmp_path, tagged_nodes):
    """A file written ways first (a tool that does not sort): the fast pass sees the ways without locations."""
    import osmium

    sorted_file = osm_dir / "darmstadt-luisenplatz.osm.pbf"
    path = tmp_path / "ways-first.osm.pbf"
    with osmium.SimpleWriter(str(path)) as writer:
        for kind in ("w", "n", "r"):
            for obj in osmium.FileProcessor(str(sorted_file)):
                if obj.type_str() != kind:
                    continue
                if kind == "n" and not tagged_nodes:
                    obj = obj.replace(tags={})
                writer.add(obj)
    source, reference = open_map(path), open_map(sorted_file)
    _same_roads(source, reference)
    assert source.stats.read_through_sorted_copy


def test_impossible_coordinates_and_junk_lanes_are_counted(tmp_path):
    nodes = {1: (50.0, 8.0), 2: (50.001, 8.0), 3: (95.0, 8.0), 4: (50.002, 8.0), 5: (50.003, 8.0)}
    path = write_osm(
        tmp_path / "odd.osm",
        nodes,
        [
            (10, [1, 2, 3, 4, 5], {"highway": "residential", "lanes": "many"}),
            (11, [1, 4], {"highway": "primary", "lanes": "2"}),
        ],
    )
    stats = open_map(path).stats
    assert stats.coordinates_rejected == 1 and stats.lanes_tags_rejected == 1 and stats.ways_with_lanes == 1
    assert stats.road_pieces == 3  # way 10 is cut at its impossible node, into 1-2 and 4-5
    assert stats.ways_cut_at_missing_nodes == 0


def test_a_new_node_does_not_take_the_id_of_a_node_the_extract_lacks(tmp_path):
    """Way 3 names node 10, cut off by the extract border; JOSM's new node -1 must not become node 10."""
    path = tmp_path / "edited.osm"
    path.write_text(
        "<?xml version='1.0'?><osm version='0.6' generator='JOSM'>"
        "<node id='-1' action='modify' lat='50.01' lon='8.0'/>"
        "<node id='1' lat='50.0' lon='8.0'/><node id='2' lat='50.001' lon='8.0'/>"
        "<node id='9' lat='50.002' lon='8.0'/>"
        "<way id='3'><nd ref='1'/><nd ref='2'/><nd ref='9'/><nd ref='10'/>"
        "<tag k='highway' v='residential'/></way>"
        "<way id='-2' action='modify'><nd ref='9'/><nd ref='-1'/><tag k='highway' v='service'/></way></osm>"
    )
    source = open_map(path)
    assert source.stats.new_objects_renumbered == 2 and source.stats.ways_cut_at_missing_nodes == 1
    lat = source.roads.lonlat[:, 1]
    assert sorted(lat.tolist()) == [50.0, 50.001, 50.002, 50.002, 50.01]  # 50.01 only once: in way -2's piece
