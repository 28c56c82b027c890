"""The map repair's conventions on hand-worked cases: the lateral sign, the road interval, the edits of a real file."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import osmium
import pytest
import shapely

from _osm import local_roads
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map
from mapval_ros.map.osm_writer import MapEdits, NewWay, write_edited_osm
from mapval_ros.study.repair_edits import WayNodes, build_edits
from mapval_ros.study.repair_fit import FrameCells, Intervals, Profiles, Ways
from mapval_ros.study.repair_measure import DriveCells, measure
from mapval_ros.study.repair_solve import WayFit, _Solution, _widths, fit_jointly

LAT, LON = 49.87, 8.66


def _grid(x: tuple[float, float], y: tuple[float, float]) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(x[0], x[1], 0.2) + 0.1, np.arange(y[0], y[1], 0.2) + 0.1)
    return np.column_stack([xs.ravel(), ys.ravel()])


def _way_map(tmp_path: Path, west_to_east: bool) -> tuple[Path, Ways, LocalFrame]:
    """One 4 m residential street along y = 0, its nodes west to east (or east to west)."""
    points = [(-60.0, 0.0), (0.0, 0.0), (60.0, 0.0)]
    path = local_roads(tmp_path / "one.osm", LAT, LON, points if west_to_east else points[::-1], [[1, 2, 3]], 4)
    frame = LocalFrame(LAT, LON)
    return path, Ways.from_roads(open_map(path).roads, frame), frame


@pytest.mark.parametrize(("west_to_east", "sign"), [(True, 1.0), (False, -1.0)])
def test_a_road_north_of_a_way_drawn_west_to_east_is_left_of_it_positive(
    tmp_path: Path, west_to_east: bool, sign: float
) -> None:
    # The world's road is 4.4 m wide between y = 0.3 and y = 4.7 (centre 2.5 m north of the mapped line); ground
    # (pavement) either side. Heading east (REP-103 yaw 0) north is left: the offset is +2.5 m; drawn the other
    # way round the same road is right of the way, -2.5 m.
    _, ways, _ = _way_map(tmp_path, west_to_east)
    road = _grid((-20, 20), (0.3, 4.7))
    ground = np.concatenate([_grid((-20, 20), (-2.5, 0.3)), _grid((-20, 20), (4.7, 6.5))])
    frame = FrameCells("f", road, ground, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.2)
    profiles = measure(DriveCells.of([frame]), np.array([frame.pose]), ways, np.zeros(len(ways.ids)))
    assert len(profiles.way) == 1 and profiles.intervals.valid[0]
    assert profiles.intervals.centre[0] == pytest.approx(sign * 2.5, abs=0.1)
    assert profiles.intervals.width[0] == pytest.approx(4.4, abs=0.15)
    assert np.allclose(
        profiles.normal[0], [0.0, sign], atol=1e-4
    )  # the way's left normal: north when drawn west to east


def test_a_glimpse_of_a_road_does_not_set_its_width_a_view_along_it_does(tmp_path: Path) -> None:
    # The world's road is 5 m wide (|y| < 2.5), mapped 4 m. One frame sees it over 35 m: 5 m is written. One sees it
    # over 2.4 m only (the view cut at a corner): a profile that short is as far off as the map (docs/study.md, *Map
    # repair*), so the width stays as mapped. A median of the profiles wrote the glimpse's 5 m.
    _, ways, _ = _way_map(tmp_path, west_to_east=True)

    def seen_over(length: float) -> FrameCells:
        x = (5.0, 5.0 + length)
        ground = np.concatenate([_grid(x, (-5.0, -2.5)), _grid(x, (2.5, 5.0))])
        return FrameCells("f", _grid(x, (-2.5, 2.5)), ground, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.2)

    along, glimpse = (fit_jointly([seen_over(length)], ways).ways for length in (35.0, 2.4))
    assert along.fitted[0] and along.width[0] == pytest.approx(5.0, abs=0.15)
    assert glimpse.fitted[0] and glimpse.width[0] == 4.0


@pytest.mark.parametrize("world_width", [4.0, 5.0, 6.0])
def test_a_width_is_measured_where_the_map_fits_the_picture_not_where_the_fix_pulls_the_frame(
    tmp_path: Path, world_width: float
) -> None:
    # One way, mapped 5 m wide, turns 60° left at (0, 0); the world's road is the same line, 4, 5 or 6 m wide. A frame
    # 18 m before the bend heading east sees both arms; its corrected pose is its true one (where the map fits its
    # picture), its GPS fix 5 m farther back. Its profile's normal is the first arm's (most of its road), so nothing
    # but the fix holds the frame along the road: the fit moves it 5 m back, and there the second arm's road and the
    # ground inside the bend fall across the first arm's profile (world 8 of the calibration bench: Briegelweg,
    # 5.47 m wide, 5.5 m at the corrected pose, 8.4 m at the fitted one; 8.1 m written). Measured at the corrected
    # pose the width is the world's: 4 m and 6 m are written, 5 m stays as mapped (3.3, 7.2 and 8.1 m before).
    points = [(-60.0, 0.0), (0.0, 0.0), (30.0, 30.0 * math.sqrt(3.0))]
    path = local_roads(tmp_path / "bend.osm", LAT, LON, points, [[1, 2, 3]], 5)
    ways = Ways.from_roads(open_map(path).roads, LocalFrame(LAT, LON))
    cells = _grid((5.0, 30.0), (-15.0, 15.0))
    on_road = shapely.distance(shapely.LineString(points), shapely.points(cells[:, 0] - 18.0, cells[:, 1]))
    on_road = on_road < world_width / 2
    frame = FrameCells("f", cells[on_road], cells[~on_road], (-18.0, 0.0, 0.0), (-23.0, 0.0, 0.0), 0.2)
    fit = fit_jointly([frame], ways)
    assert fit.poses[0, 0] == pytest.approx(-23.0, abs=0.5)  # the fix holds the frame along the road: it moved
    assert fit.ways.width[0] == pytest.approx(world_width, abs=0.15)


def _profiles(valid: list[bool], width: list[float], seen_m: float) -> Profiles:
    """Profiles of way 0 by frames 0, 1, …, each seen over ``seen_m`` along it, centred on the line."""
    n, w = len(valid), np.array(width)
    iv = Intervals(-w / 2, w / 2, np.full(n, 1000), np.array(valid))
    return Profiles(np.arange(n), np.zeros(n, np.int64), np.tile([0.0, 1.0], (n, 1)), iv, w * seen_m)


def test_a_frame_whose_start_shows_no_edges_of_a_way_gives_its_width_at_the_fitted_pose(tmp_path: Path) -> None:
    # Way 0, mapped 4 m. Frame 0's correction put it elsewhere: at its starting pose its profile of the way has no
    # two edges; the fit moved it onto the road, where it sees the way over 30 m, 6 m wide. Frame 1 sees it 6 m
    # wide at its start and 9 m at its fitted pose (pulled along a bend). Written: both frames' 6 m (σ 0.2·√1.25 m,
    # weight 20 m⁻² each) with the map's 4 m (σ 0.8 m, weight 1.5625 m⁻²): (2·20·6 + 1.5625·4) / 41.5625.
    _, ways, _ = _way_map(tmp_path, west_to_east=True)
    ways = replace(ways, width=np.array([4.0]))
    first, last = _profiles([False, True], [3.0, 6.0], 30.0), _profiles([True, True], [6.0, 9.0], 30.0)
    n = 2
    solution = _Solution(
        np.array([True]), np.zeros(1), np.ones(1), np.zeros((n, 2)), np.arange(n), np.zeros(n), 1.0,
        np.zeros(n, bool), np.ones(n),
    )  # fmt: skip
    width = _widths(ways, first, last, solution, np.zeros(n, bool))
    assert width[0] == pytest.approx((2 * 20 * 6 + 1.5625 * 4) / 41.5625)
    # A frame the fit left out (its fix far from its fitted pose) gives nothing: frame 1's 6 m alone.
    alone = _widths(ways, first, last, solution, np.array([True, False]))
    assert alone[0] == pytest.approx((20 * 6 + 1.5625 * 4) / 21.5625)


def test_a_positive_offset_moves_the_nodes_left_and_the_edits_read_back(tmp_path: Path) -> None:
    path, ways, frame = _way_map(tmp_path, west_to_east=True)
    fit = WayFit(np.array([True]), np.array([1.0]), np.array([5.2]), np.array([3]), np.array([0.05]), np.array([0.1]))
    added = []
    edits, changes = build_edits(WayNodes.read(path, {int(i) for i in ways.ids}), frame, ways, fit, added)
    assert [c.change for c in changes] == ["offset+width"]
    out = tmp_path / "repaired.osm"
    with out.open("w") as f:
        write_edited_osm(path, [(edits, f)])
    text = out.read_text()
    assert 'upload="false"' in text and text.count('action="modify"') == 4  # three nodes and the way
    roads = open_map(out).roads
    x, y = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
    assert np.allclose(y, 1.0, atol=0.01) and np.allclose(x, [-60, 0, 60], atol=0.01)  # 1 m north: left of east
    assert roads.width.tolist() == [pytest.approx(5.2)]
    (tags,) = [dict(w.tags) for w in osmium.FileProcessor(str(out), osmium.osm.WAY)]
    assert tags["width"] == "5.2" and tags["mapval:offset"] == "+1.00" and tags["mapval:frames"] == "3"


def test_added_ways_get_negative_ids_and_every_reader_takes_them(tmp_path: Path) -> None:
    path, _, frame = _way_map(tmp_path, west_to_east=True)
    lat, lon = frame.to_geodetic(np.array([0.0, 0.0]), np.array([10.0, 40.0]))
    edits = MapEdits(new_ways=[NewWay({"highway": "service", "width": "3.0", "source": "mapval"}, np.c_[lon, lat])])
    out = tmp_path / "added.osm"
    with out.open("w") as f:
        write_edited_osm(path, [(edits, f)])
    ways = [(w.id, [n.ref for n in w.nodes], dict(w.tags)) for w in osmium.FileProcessor(str(out), osmium.osm.WAY)]
    assert ways[-1] == (-1, [-1, -2], {"highway": "service", "width": "3.0", "source": "mapval"})
    source = open_map(out)  # the project's reader renumbers the new objects (as for a JOSM file)
    assert source.stats.road_ways == 2 and source.stats.new_objects_renumbered == 3
