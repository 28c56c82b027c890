"""``mapval map info|index|render`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from _commands import mapval
from _osm import LAT0, LAT1, LON, north_south
from mapval_ros.cli import main


def test_info_json_has_the_documented_keys(osm_dir, capsys):
    assert main(["map", "info", str(osm_dir / "frankfurt-kreuz.osm.pbf"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in (
        "road_ways",
        "length_km",
        "area_km2",
        "bbox",
        "ways_with_width_tag",
        "ways_with_lanes",
        "ways_per_class",
        "skipped",
    ):
        assert key in info
    assert info["road_ways"] > 1000 and info["ways_per_class"]["motorway"] > 0
    min_lon, min_lat, max_lon, max_lat = info["bbox"]
    assert 8.5 < min_lon < max_lon < 8.7 and 50.0 < min_lat < max_lat < 50.1
    assert info["skipped"]["tunnel"] > 0


def test_index_then_info_on_the_index(osm_dir, tmp_path, capsys):
    out = tmp_path / "kreuz.roads.sqlite"
    assert main(["map", "index", str(osm_dir / "frankfurt-kreuz.osm.pbf"), "-o", str(out)]) == 0
    assert out.is_file()
    capsys.readouterr()
    assert main(["map", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "index" and info["road_ways"] > 1000


_WAY = b"<node id='2' lat='49.1' lon='8.0'/><way id='3'><nd ref='1'/><nd ref='2'/><tag k='highway' v='primary'/></way>"


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"\x00garbage" * 100,
        b"<osm version='0.6'><node id='1'",
        None,
        "directory",
        b"<osm version='0.6'><node id='1' lat='abc' lon='8.0'/>" + _WAY + b"</osm>",
        b"<osm version='0.6'><node id='1' lat='nan' lon='8.0'/>" + _WAY + b"</osm>",
        b"<osm version='0.6'><node id='1' lat='49.0' lon='8.0' timestamp='2015-21-01T00:00:00Z'/>" + _WAY + b"</osm>",
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.osm"
    if content == "directory":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    result = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "map", "info", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mapval map: error:") and str(path) in lines[0]
    assert ("is a directory" in lines[0]) == (content == "directory")


def test_roadless_file_and_empty_spot_are_errors(tmp_path, capsys):
    roadless = tmp_path / "paths.osm"
    roadless.write_text(
        '<?xml version="1.0"?><osm version="0.6"><node id="1" lat="49.0" lon="8.0"/>'
        '<node id="2" lat="49.001" lon="8.0"/><way id="3"><nd ref="1"/><nd ref="2"/>'
        '<tag k="highway" v="cycleway"/></way></osm>'
    )
    assert main(["map", "info", str(roadless)]) == 2
    assert "no roads" in capsys.readouterr().err
    road = north_south(tmp_path)
    assert main(["map", "render", str(road), "--lat", "10", "--lon", "10", "-o", str(tmp_path / "x.png")]) == 2
    assert "no roads within" in capsys.readouterr().err
    assert (
        main(
            [
                "map",
                "render",
                str(road),
                "--lat",
                str(LAT0),
                "--lon",
                str(LON),
                "--radius",
                "-1",
                "-o",
                str(tmp_path / "x.png"),
            ]
        )
        == 2
    )


def _dark(image: np.ndarray) -> np.ndarray:
    return np.all(image < 100, axis=-1)


def test_render_north_up_and_heading_up(tmp_path):
    road = north_south(tmp_path)  # 8 m wide, north-south through the centre
    lat = 0.5 * (LAT0 + LAT1)
    north = tmp_path / "north.png"
    east = tmp_path / "east.png"
    at = ("map", "render", road, "--lat", lat, "--lon", LON, "--radius", 50, "--size", 400)
    mapval(*at, "-o", north)
    mapval(*at, "--heading", 90, "-o", east)
    a, b = cv2.imread(str(north)), cv2.imread(str(east))
    assert a.shape == b.shape == (400, 400, 3)
    # North up: a vertical band 8 m = 32 px wide in the middle rows; heading east up: the road runs across.
    row = _dark(a[300])
    cols = np.flatnonzero(row[100:300]) + 100
    assert cols.min() == pytest.approx(200 - 16, abs=2) and cols.max() == pytest.approx(200 + 16, abs=2)
    column = _dark(b[:, 300])
    rows = np.flatnonzero(column[100:300]) + 100
    assert rows.min() == pytest.approx(200 - 16, abs=2) and rows.max() == pytest.approx(200 + 16, abs=2)


def test_config_option_changes_what_counts_as_road(osm_dir, tmp_path, capsys):
    import yaml

    from mapval_ros.resources import config_path

    data = yaml.safe_load(config_path("roads.yaml").read_text())
    data["road_classes"].remove("service")
    del data["default_width_m"]["service"]
    custom = tmp_path / "no_service.yaml"
    custom.write_text(yaml.safe_dump(data))
    path = str(osm_dir / "berlin-miraustr.osm.pbf")
    assert main(["map", "info", path, "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert main(["map", "info", path, "--json", "--config", str(custom)]) == 0
    narrowed = json.loads(capsys.readouterr().out)
    assert "service" not in narrowed["ways_per_class"]
    assert narrowed["road_ways"] == default["road_ways"] - default["ways_per_class"]["service"]


def test_index_refuses_an_index_as_input_and_its_own_source(osm_dir, tmp_path, capsys):
    out = tmp_path / "a.sqlite"
    assert main(["map", "index", str(osm_dir / "darmstadt-luisenplatz.osm.pbf"), "-o", str(out)]) == 0
    assert main(["map", "index", str(out), "-o", str(tmp_path / "b.sqlite")]) == 2
    assert "already a road index" in capsys.readouterr().err
    assert main(["map", "index", str(out), "-o", str(out)]) == 2
