"""The study's map repair end to end, on a generated world whose map is wrong in a known way.

The world (``mapval synth`` on the real Komponistenviertel extract) moves each way sideways by N(0, 0.8²) m,
scales its width by 0.75–1.3 and lacks half of the service roads in the map; the seed puts one of those service
roads in view of three frames. The GPS is good (0.3 m, 1°): a way's offset is only known as well as the frames'
GPS fixes, averaged over the frames that see it, say where the road is (docs/study.md, *Map repair*).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import osmium
import pytest
import shapely

from _study import EXTRACT, SIZE, Generated
from mapval_ros.cli import main
from mapval_ros.dataset.vehicle import read_vehicle, write_vehicle
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map
from mapval_ros.study.repair import CHANGE_FIELDS, FOLDS
from mapval_ros.study.repair_edits import WayNodes
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.map_error import MapDistortion
from mapval_ros.synth.truth import read_truth
from mapval_ros.synth.world_ways import world_ways

ERROR = MapDistortion(0.8, (0.75, 1.3), 0.5)
SEED = 4
BIAS_EAST_M = 3.0


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory, osm_dir: Path) -> Generated:
    root = tmp_path_factory.mktemp("repair_world")
    synthesize(
        root,
        osm_dir / EXTRACT,
        frames=30,
        seed=SEED,
        gps_noise_m=0.3,
        heading_noise_deg=1.0,
        size=SIZE,
        errors="none",
        map_error=ERROR,
    )
    truth = read_truth(root)
    return Generated(root, Path(next(iter(truth.values()))["map"]), truth)


def _study(data: Generated, out: Path, *extra: str) -> Path:
    assert main(data.study_args(out, "--examples", "0", *extra)) == 0
    return out


@pytest.fixture(scope="module")
def report(world: Generated, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _study(world, tmp_path_factory.mktemp("repair_report") / "report")


@pytest.fixture(scope="module")
def biased_report(world: Generated, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same drive with every GPS fix 3 m further east (a datum error): files linked, vehicle JSONs rewritten."""
    root = tmp_path_factory.mktemp("biased")
    for path in world.root.rglob("*"):
        if path.is_file():
            target = root / path.relative_to(world.root)
            target.parent.mkdir(parents=True, exist_ok=True)
            if path.name.endswith("_vehicle.json"):
                state = read_vehicle(path)
                lat, lon = LocalFrame(state.lat, state.lon).to_geodetic(BIAS_EAST_M, 0.0)
                write_vehicle(target, replace(state, lat=float(lat), lon=float(lon)))
            else:
                os.symlink(path, target)
    return _study(Generated(root, world.map_file, world.truth), tmp_path_factory.mktemp("biased_report") / "report")


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _changes(report: Path) -> list[dict[str, str]]:
    with (report / "map_changes.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_repair_recovers_the_worlds_widths_and_offsets(report: Path, osm_dir: Path) -> None:
    world = world_ways(osm_dir / EXTRACT, ERROR, SEED)
    rows = [r for r in _changes(report) if r["change"] != "added"]
    assert len(rows) >= 5
    ids = [int(r["way_id"]) for r in rows]
    shift, width, mapped = (np.array([t[i] for i in ids]) for t in (world.shift, world.world_width, world.map_width))
    offset = np.array([float(r["offset_m"]) for r in rows])
    after = np.array([float(r["width_after_m"]) for r in rows])
    assert np.array([float(r["width_before_m"]) for r in rows]) == pytest.approx(mapped, abs=0.05)
    width_error = np.abs(after - width)
    assert np.median(width_error) < 0.25 and width_error.max() < 0.7
    assert np.sqrt(np.mean((mapped - width) ** 2)) > 3 * np.sqrt(np.mean(width_error**2))  # the map was worse
    offset_rms, shift_rms = np.sqrt(np.mean((offset - shift) ** 2)), np.sqrt(np.mean(shift**2))
    assert offset_rms < 0.85 * shift_rms, (offset_rms, shift_rms)
    # Where an offset was written (beyond its σ) the line is nearer the world's than the map's was.
    moved = np.array(["offset" in r["change"] for r in rows])
    assert moved.sum() >= 5 and _rms(offset[moved] - shift[moved]) < 0.7 * _rms(shift[moved])
    assert all(int(r["frames"]) >= 1 for r in rows) and all(float(r["residual_m"]) < 0.2 for r in rows)


def test_the_unmapped_service_road_seen_in_several_frames_is_added(
    report: Path, world: Generated, osm_dir: Path
) -> None:
    added = [r for r in _changes(report) if r["change"] == "added"]
    assert added and all(int(r["way_id"]) < 0 and int(r["frames"]) >= 2 for r in added)
    unmapped = set(next(iter(world.truth.values()))["map_error"]["unmapped_way_ids"])
    lines = {
        int(f["properties"]["way_id"]): shapely.LineString(f["geometry"]["coordinates"])
        for f in json.loads((report / "map_changes.geojson").read_text())["features"]
    }
    roads = open_map(osm_dir / EXTRACT).roads  # the world's ways, unmapped ones too, where the map had them
    frame = LocalFrame(*(float(v) for v in (np.mean(roads.lonlat[:, 1]), np.mean(roads.lonlat[:, 0]))))
    x, y = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
    piece = np.repeat(np.arange(len(roads)), roads.lengths)
    centrelines = {
        int(w): shapely.LineString(np.column_stack([x[piece == k], y[piece == k]])) for k, w in enumerate(roads.way_id)
    }
    for r in added:
        coords = np.asarray(lines[int(r["way_id"])].coords)
        ax, ay = frame.to_local(coords[:, 1], coords[:, 0])
        middle = shapely.Point(ax.mean(), ay.mean())
        nearest = min(centrelines, key=lambda w: centrelines[w].distance(middle))
        assert nearest in unmapped and centrelines[nearest].distance(middle) < 2.0, r


def _osm(path: Path) -> tuple[dict[int, tuple[float, float]], dict[int, tuple[list[int], dict[str, str]]]]:
    nodes, ways = {}, {}
    for obj in osmium.FileProcessor(str(path)):
        if isinstance(obj, osmium.osm.Node):
            nodes[obj.id] = (obj.location.lon, obj.location.lat)
        elif isinstance(obj, osmium.osm.Way):
            ways[obj.id] = ([n.ref for n in obj.nodes], dict(obj.tags))
    return nodes, ways


def test_ways_no_frame_saw_stay_as_mapped_and_changed_ways_say_so(report: Path, world: Generated) -> None:
    given_nodes, given_ways = _osm(world.map_file)
    nodes, ways = _osm(report / "repaired.osm")
    changed = {int(r["way_id"]) for r in _changes(report)}
    assert set(given_ways) == {w for w in ways if w > 0} and len(ways) - len(given_ways) == sum(w < 0 for w in changed)
    moved = {n for n in given_nodes if nodes[n] != given_nodes[n]}
    for way_id, (refs, tags) in given_ways.items():
        if way_id in changed:
            new_tags = ways[way_id][1]
            assert new_tags["width"] == f"{float(new_tags['width']):.1f}" and new_tags["mapval:repair"]
            assert ("mapval:offset" in new_tags) == ("offset" in new_tags["mapval:repair"])
            assert {k: v for k, v in new_tags.items() if not k.startswith("mapval:") and k != "width"} == {
                k: v for k, v in tags.items() if k != "width"
            }
        else:
            assert ways[way_id] == (refs, tags)
    # A node moves only for a changed way through it: every other way keeps its geometry where no changed way meets it.
    through_changed = {n for w in changed if w > 0 for n in given_ways[w][0]}
    assert moved and moved <= through_changed
    text = (report / "repaired.osm").read_text()
    assert text.count('action="modify"') == len(moved) + sum(w > 0 for w in changed)


def test_repaired_osm_and_the_change_lists_are_read_by_every_reader(report: Path, world: Generated) -> None:
    given, repaired = open_map(world.map_file), open_map(report / "repaired.osm")
    rows = _changes(report)
    added = sum(r["change"] == "added" for r in rows)
    assert repaired.stats.road_ways == given.stats.road_ways + added
    assert repaired.stats.new_objects_renumbered > 0  # the added ways' negative ids, as in a JOSM file
    assert main(["map", "info", str(report / "repaired.osm")]) == 0
    assert list(rows[0]) == list(CHANGE_FIELDS)
    features = json.loads((report / "map_changes.geojson").read_text())["features"]
    assert [f["properties"]["way_id"] for f in features] == [int(r["way_id"]) for r in rows]
    assert all(f["geometry"]["type"] == "LineString" and len(f["geometry"]["coordinates"]) >= 2 for f in features)


def test_the_study_is_reported_on_the_repaired_map(report: Path) -> None:
    summary = json.loads((report / "summary.json").read_text())["repair"]
    assert summary["ways_changed"] + summary["ways_added"] == len(_changes(report))
    assert summary["frames_placed"] == summary["frames"]  # a 0.3 m GPS places every frame well enough to add roads
    assert summary["dice_gt_repaired_map"]["mean"] > summary["dice_gt_given_map"]["mean"] + 0.01
    assert (report / "map_repair.png").is_file()
    # Each fold of the frames was judged again on a map repaired from the other folds only.
    assert summary["folds"] == FOLDS and sorted(p.name for p in (report / "repaired").iterdir()) == [
        str(k + 1) for k in range(FOLDS)
    ]
    folds = [report / "repaired" / str(k + 1) for k in range(FOLDS)]
    judged = [{json.loads(line).get("frame") for line in (h / "frames.jsonl").open()} - {None} for h in folds]
    assert sum(map(len, judged)) == len(set().union(*judged)) == summary["frames"]  # each frame in one fold
    maps = [(h / "repaired.osm").read_bytes() for h in folds] + [(report / "repaired.osm").read_bytes()]
    assert len(set(maps)) == FOLDS + 1
    text = (report / "report.md").read_text()
    assert "## Map repair" in text and "](map_repair.png)" in text
    with (report / "frames.csv").open(newline="") as f:
        dice = np.array([float(r["dice_gt"]) for r in csv.DictReader(f)])
    assert np.nanmean(dice) == pytest.approx(summary["dice_gt_repaired_map"]["mean"], abs=1e-6)


def test_a_common_gps_bias_does_not_move_the_map(report: Path, biased_report: Path) -> None:
    plain = {int(r["way_id"]): r for r in _changes(report) if r["change"] != "added"}
    biased = {int(r["way_id"]): r for r in _changes(biased_report) if r["change"] != "added"}
    common = sorted(set(plain) & set(biased))
    assert len(common) >= 4 and len(common) >= 0.6 * len(plain)
    difference = np.array([float(biased[w]["offset_m"]) - float(plain[w]["offset_m"]) for w in common])
    # A map that followed the fixes would move each way by the bias across it: 3 m × |east · its normal|.
    _, ways = _osm(report / "repaired.osm")
    nodes, _ = _osm(report / "repaired.osm")
    across = []
    for w in common:
        (a, b), frame = [nodes[n] for n in ways[w][0][:2]], LocalFrame(49.87, 8.67)
        x, y = frame.to_local(np.array([a[1], b[1]]), np.array([a[0], b[0]]))
        across.append(BIAS_EAST_M * abs(float(y[1] - y[0])) / float(np.hypot(x[1] - x[0], y[1] - y[0])))
    assert np.median(across) > 1.0  # the bias would show
    # An offset is written only where it is significant, so a way near that line can be written in one drive and
    # not the other; the map as a whole does not follow the fixes.
    assert np.median(np.abs(difference)) < 0.2 and np.abs(difference).mean() < 0.3 * np.mean(across), difference


def test_no_repair_studies_the_map_as_given(world: Generated, tmp_path: Path) -> None:
    out = _study(world, tmp_path / "plain", "--no-repair")
    assert not (out / "repaired.osm").exists() and not (out / "repaired").exists()
    assert "repair" not in json.loads((out / "summary.json").read_text())


def test_a_resumed_study_repairs_the_map_as_the_views_of_its_first_pass_did(world: Generated, tmp_path: Path) -> None:
    """Resumed frames come without the first pass's views, so the repair decodes their ground truth: the same map."""
    out = _study(world, tmp_path / "report")
    written = {name: (out / name).read_bytes() for name in ("repaired.osm", "map_changes.csv")}
    _study(world, out, "--resume")
    assert {name: (out / name).read_bytes() for name in written} == written


def _linked(world: Generated, root: Path, wanted: Callable[[int], bool]) -> Generated:
    """``world``'s files whose frame index ``wanted`` takes (and the map, truth) linked into ``root``."""
    for path in world.root.rglob("*"):
        index = path.name.split("_")[1] if path.name.count("_") >= 2 else None
        target = root / path.relative_to(world.root)
        if path.is_file() and not target.exists() and (index is None or wanted(int(index))):
            target.parent.mkdir(parents=True, exist_ok=True)
            os.symlink(path, target)
    return Generated(root, world.map_file, world.truth)


def test_a_study_resumed_on_more_frames_judges_each_fold_on_its_new_map_only(
    world: Generated, report: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The repair learns from the larger first pass and writes other fold maps at the same paths: their folds'
    records of the old maps are judged again; resumed on the same frames, each fold's records are kept."""
    out = _study(_linked(world, tmp_path / "data", lambda i: i < 20), tmp_path / "report")
    old_map = (out / "repaired" / "1" / "repaired.osm").read_bytes()
    every = _linked(world, tmp_path / "data", lambda i: True)
    _study(every, out, "--resume")
    assert (out / "repaired" / "1" / "repaired.osm").read_bytes() != old_map
    assert "judged again" in capsys.readouterr().err
    assert (out / "frames.csv").read_bytes() == (report / "frames.csv").read_bytes()
    folds = {p: p.read_bytes() for p in sorted((out / "repaired").glob("*/frames.jsonl"))}
    _study(every, out, "--resume")
    assert {p: p.read_bytes() for p in folds} == folds and "judged again" not in capsys.readouterr().err


def test_the_map_files_way_nodes_are_read_once_for_all_the_fits(
    world: Generated, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The whole drive's fit and each fold's edit the same ways: a country's map file is read for their nodes once
    a study, not once a fit."""
    reads = []
    real = WayNodes.read.__func__  # type: ignore[attr-defined]

    def counted(cls: type[WayNodes], path: Path, way_ids: set[int]) -> WayNodes:
        reads.append(path)
        return real(cls, path, way_ids)

    monkeypatch.setattr(WayNodes, "read", classmethod(counted))
    out = _study(world, tmp_path / "report")
    assert reads == [world.map_file]
    assert all((out / "repaired" / str(k) / "repaired.osm").exists() for k in range(1, FOLDS + 1))
