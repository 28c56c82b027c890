"""``mapval synth`` with map error: the world the frames are drawn from differs from the map, seeded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import osmium
import pytest

from mapval_ros.cli import main
from mapval_ros.errors import ConfigError
from mapval_ros.map import open_map
from mapval_ros.synth.generate import world_tile
from mapval_ros.synth.map_error import MapError
from mapval_ros.synth.truth import read_truth

EXTRACT = "darmstadt-komponistenviertel.osm.pbf"


def _way_ids(path: Path) -> set[int]:
    return {w.id for w in osmium.FileProcessor(str(path), osmium.osm.WAY)}


def test_the_world_differs_from_the_map_by_the_drawn_shifts_and_widths(osm_dir: Path) -> None:
    source = open_map(osm_dir / EXTRACT)
    error = MapError(0.8, (0.75, 1.3), 0.0)
    world, unmapped = world_tile(source, error, np.random.default_rng(3))
    again, _ = world_tile(source, error, np.random.default_rng(3))
    plain, _ = world_tile(source, MapError(), np.random.default_rng(3))
    assert len(unmapped) == 0 and len(world) == len(plain)
    assert all(a.equals(b) for a, b in zip(world.polygons, again.polygons, strict=True))  # seeded
    ratio = world.segments.width / plain.segments.width
    assert ratio.min() >= 0.75 - 1e-9 and ratio.max() <= 1.3 + 1e-9 and ratio.std() > 0.1
    # Per way one lateral shift: the centreline midpoints move across the road, σ about 0.8 m.
    moved = 0.5 * (world.segments.start + world.segments.end) - 0.5 * (plain.segments.start + plain.segments.end)
    normal = np.column_stack([-plain.segments.direction[:, 1], plain.segments.direction[:, 0]])
    across = np.einsum("ij,ij->i", moved, normal)
    along = np.einsum("ij,ij->i", moved, plain.segments.direction)
    per_road = np.array([np.median(across[plain.segments.road == r]) for r in np.unique(plain.segments.road)])
    assert 0.5 < per_road.std() < 1.1 and np.abs(along).max() < 0.5 + 1e-6 + np.abs(across).max()


def test_unmapped_service_roads_are_in_the_world_not_in_the_written_map(tmp_path: Path, osm_dir: Path) -> None:
    out = tmp_path / "d"
    assert (
        main(
            [
                "synth",
                "--map",
                str(osm_dir / EXTRACT),
                "--out",
                str(out),
                "--frames",
                "2",
                "--size",
                "256x128",
                "--seed",
                "1",
                "--map-shift",
                "0.8",
                "--map-width",
                "0.75,1.3",
                "--unmapped-service",
                "0.5",
            ]
        )
        == 0
    )
    truth = next(iter(read_truth(out).values()))
    unmapped = set(truth["map_error"]["unmapped_way_ids"])
    assert truth["map"] == str(out / "map.osm.pbf") and truth["map_error"]["shift_sigma_m"] == 0.8
    source_ways, map_ways = _way_ids(osm_dir / EXTRACT), _way_ids(out / "map.osm.pbf")
    assert unmapped and unmapped <= source_ways and not unmapped & map_ways
    assert map_ways == source_ways - unmapped
    roads = open_map(osm_dir / EXTRACT).roads
    service = {int(w) for w, h in zip(roads.way_id, roads.highway, strict=True) if roads.classes[h] == "service"}
    assert unmapped <= service and 0.25 < len(unmapped) / len(service) < 0.75


@pytest.mark.parametrize(
    "args, message",
    [
        (["--map-width", "1.3,0.75"], "width factors"),
        (["--map-width", "wide"], "--map-width must be LOW,HIGH"),
        (["--map-shift", "-1"], "map shift"),
        (["--unmapped-service", "2"], "unmapped share"),
    ],
)
def test_bad_map_error_options_are_one_line(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    assert main(["synth", "--out", str(tmp_path / "d"), "--frames", "1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    with pytest.raises(ConfigError):
        MapError(0.0, (0.1, 1.0))


def test_two_drives_over_one_world_share_its_map_error_not_their_poses(tmp_path: Path, osm_dir: Path) -> None:
    def drive(name: str, seed: int, world_seed: int) -> dict[str, dict]:
        args = ["synth", "--map", str(osm_dir / EXTRACT), "--out", str(tmp_path / name), "--frames", "2"]
        args += ["--size", "128x64", "--seed", str(seed), "--world-seed", str(world_seed), "--map-shift", "0.8"]
        assert main([*args, "--unmapped-service", "0.5"]) == 0
        return read_truth(tmp_path / name)

    first, second, other_world = drive("a", 1, 7), drive("b", 2, 7), drive("c", 1, 8)
    one, two, three = (next(iter(t.values())) for t in (first, second, other_world))
    assert one["world_seed"] == two["world_seed"] == 7 and (one["seed"], two["seed"]) == (1, 2)
    assert one["map_error"]["unmapped_way_ids"] == two["map_error"]["unmapped_way_ids"]
    assert one["map_error"]["unmapped_way_ids"] != three["map_error"]["unmapped_way_ids"]
    assert _way_ids(tmp_path / "a" / "map.osm.pbf") == _way_ids(tmp_path / "b" / "map.osm.pbf")
    assert {(f["true_lat"], f["true_lon"]) for f in first.values()}.isdisjoint(
        (f["true_lat"], f["true_lon"]) for f in second.values()
    )
