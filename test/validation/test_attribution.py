"""Errors named by their road: FN cells go to the road they lie on, FP cells to the nearest road or off-map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from _lanelet2 import ORIGIN, two_lane_road
from _osm import write_osm
from _scenes import make_tile
from _side_street import street_frame
from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.map import open_map
from mapval_ros.map.tile import MapTile
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON, write_town
from mapval_ros.validation import palette
from mapval_ros.validation.attribution import Attribution, RoadAttributor, RoadError
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.fov import FovRasterizer
from mapval_ros.validation.overlay import LEGEND_HEIGHT, ascii_text
from mapval_ros.validation.validator import FrameValidator

GRID = BevGrid()  # 5–40 m ahead, ±18 m, 0.2 m cells: cell centres at odd tenths of a metre
CELL_M2 = 0.04
LAT, LON = 49.8728, 8.6512
WILHELMINEN, KASINO, RHEIN = 4312, 77, 9001


def _pose(tile: MapTile, x: float, y: float, yaw: float) -> GeoPose:
    lat, lon = tile.frame.to_geodetic(x, y)
    return GeoPose(float(lat), float(lon), yaw)


def _band(forward: tuple[float, float], left: tuple[float, float]) -> np.ndarray:
    """Grid cells whose centre is ``forward[0] < x < forward[1]`` ahead and ``left[0] < y < left[1]`` to the left."""
    x, y = GRID.centres()
    return (x > forward[0]) & (x < forward[1]) & (y > left[0]) & (y < left[1])


@pytest.fixture(scope="module")
def three_streets(tmp_path_factory: pytest.TempPathFactory) -> MapTile:
    """North-south Wilhelminenstraße (6 m, x −3..3) and Kasinostraße (4 m, x 8..12), and an east-west
    Rheinstraße (4 m, y 41..45) 1 m beyond the far edge of the view of a vehicle at (0, 0) heading north."""
    frame = LocalFrame(LAT, LON)
    points = [(0.0, -300.0), (0.0, 300.0), (10.0, -300.0), (10.0, 300.0), (-300.0, 43.0), (300.0, 43.0)]
    lats, lons = frame.to_geodetic(*zip(*points, strict=True))
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lats, lons, strict=True))}
    path = write_osm(
        tmp_path_factory.mktemp("osm") / "streets.osm",
        nodes,
        [
            (WILHELMINEN, [1, 2], {"highway": "residential", "name": "Wilhelminenstraße", "width": "6"}),
            (KASINO, [3, 4], {"highway": "tertiary", "name": "Kasinostraße", "width": "4"}),
            (RHEIN, [5, 6], {"highway": "primary", "ref": "B 26", "width": "4"}),
        ],
    )
    return open_map(path).tile(LAT, LON, 400.0)


def test_fn_cells_split_between_two_ways_are_counted_as_by_hand(three_streets: MapTile) -> None:
    tile = three_streets
    pose = _pose(tile, 0.0, 0.0, math.pi / 2)  # heading north: left is west, Kasinostraße is on the right
    map_road = FovRasterizer(GRID).rasterize(tile, pose)
    fn = _band((10.0, 20.0), (-18.0, 18.0)) & map_road  # the segmentation missed all road 10–20 m ahead
    result = RoadAttributor(GRID).attribute(tile, pose, np.zeros(GRID.shape, bool), fn, positions=True)
    # By hand: 50 rows (x 10.1 … 19.9); Wilhelminenstraße |y| < 3 has 30 columns (y −2.9 … 2.9),
    # Kasinostraße −12 < y < −8 has 20 (y −11.9 … −8.1): 1500 and 1000 cells of 0.04 m².
    assert result.top_fn(5) == [
        RoadError(WILHELMINEN, "Wilhelminenstraße", "residential", 0.0, pytest.approx(60.0)),
        RoadError(KASINO, "Kasinostraße", "tertiary", 0.0, pytest.approx(40.0)),
    ]
    worst = result.worst_fn
    assert worst.label == f"Wilhelminenstraße (way {WILHELMINEN})" and worst is result.worst
    assert worst.place(worst.fn_m2) == f"on Wilhelminenstraße (way {WILHELMINEN}, 60 m²)"
    assert worst.fn_at == pytest.approx((124.5, 89.5)) and worst.fp_at is None  # rows 100–149, columns 75–104
    assert result.worst_fp is None


def test_fp_cells_go_to_the_nearest_road_within_reach_even_beyond_the_view_else_off_map(three_streets: MapTile) -> None:
    tile = three_streets
    pose = _pose(tile, 0.0, 0.0, math.pi / 2)
    fp = (
        _band((10.0, 20.0), (3.0, 4.0))  # 0–1 m beyond Wilhelminenstraße's west edge: 5 × 50 cells
        | _band((10.0, 20.0), (-7.4, -6.4))  # 0.6–1.4 m from Kasinostraße, 3.6–4.4 m from Wilhelminenstraße
        | _band((10.0, 20.0), (15.0, 18.0))  # 12 m from any road: 15 × 50 cells off the map
        | _band((39.0, 40.0), (8.0, 12.0))
    )  # 1–2 m before Rheinstraße, which is outside the grid: 5 × 20
    result = RoadAttributor(GRID).attribute(tile, pose, fp, np.zeros(GRID.shape, bool), positions=True)
    by_way = {r.way_id: r.fp_m2 for r in result.roads}
    assert by_way == {
        WILHELMINEN: pytest.approx(10.0),
        KASINO: pytest.approx(10.0),
        None: pytest.approx(30.0),
        RHEIN: pytest.approx(4.0),
    }
    worst = result.worst_fp
    assert worst.off_map and worst.label == "off-map" and worst.place(worst.fp_m2) == "off the map (30 m²)"
    assert worst.fp_at == pytest.approx((124.5, 7.0))  # rows 100–149, columns 0–14
    rhein = next(r for r in result.roads if r.way_id == RHEIN)
    assert rhein.place(rhein.fp_m2) == f"on B 26 (way {RHEIN}, 4.0 m²)"
    assert [r.label for r in result.top_fp(4)][1:] == [
        f"Kasinostraße (way {KASINO})",
        f"Wilhelminenstraße (way {WILHELMINEN})",
        f"B 26 (way {RHEIN})",
    ]


def test_a_frame_without_errors_names_no_road(three_streets: MapTile) -> None:
    none = np.zeros(GRID.shape, bool)
    result = RoadAttributor(GRID).attribute(three_streets, _pose(three_streets, 0.0, 0.0, 0.3), none, none)
    assert result.roads == () and result.worst_fn is None and result.worst_fp is None


def test_masks_of_another_grid_are_refused(three_streets: MapTile) -> None:
    wrong = np.zeros((10, 10), bool)
    with pytest.raises(ValueError, match="grid's shape"):
        RoadAttributor(GRID).attribute(three_streets, _pose(three_streets, 0.0, 0.0, 0.0), wrong, wrong)


def test_where_roads_overlap_the_cells_go_to_the_widest(three_streets: MapTile) -> None:
    tile = three_streets
    pose = _pose(tile, 0.0, 20.0, math.pi / 2)  # Rheinstraße crosses the view 21–25 m ahead
    map_road = FovRasterizer(GRID).rasterize(tile, pose)
    result = RoadAttributor(GRID).attribute(tile, pose, np.zeros(GRID.shape, bool), map_road)
    by_way = {r.way_id: r.fn_m2 for r in result.roads}
    # Rheinstraße: 20 rows × 180 columns, less the crossing with the wider Wilhelminenstraße (20 × 30);
    # Kasinostraße is as wide as Rheinstraße and listed first in the map: its crossing (20 × 20) stays Kasinostraße's.
    assert by_way[RHEIN] == pytest.approx((180 - 30 - 20) * 20 * CELL_M2)
    assert by_way[WILHELMINEN] == pytest.approx(30 * 175 * CELL_M2)
    assert by_way[KASINO] == pytest.approx(20 * 175 * CELL_M2)


def test_lanelets_are_named_by_their_lanelet_id(tmp_path: Path, lanelet2_library: None) -> None:
    road = two_lane_road()
    tile = open_map(road.map.write(tmp_path / "lanes.osm")).tile(*ORIGIN, 250.0)
    pose = _pose(tile, 20.0, 0.05, 0.0)  # heading east, 5 cm left of the line between the lanes
    map_road = FovRasterizer(GRID).rasterize(tile, pose)
    fn = _band((10.0, 20.0), (-18.0, 18.0)) & map_road
    result = RoadAttributor(GRID).attribute(tile, pose, np.zeros(GRID.shape, bool), fn)
    # Heading east, left is north: the eastbound lane (y 0..3.5) is lateral −0.05..3.45, 17 columns
    # (0.1 … 3.3); the westbound lane (y −3.5..0) is −3.55..−0.05, 18 columns (−0.1 … −3.5); 50 rows each.
    by_lanelet = {r.way_id: (r.highway, r.fn_m2) for r in result.roads}
    assert by_lanelet == {
        road.east: ("road", pytest.approx(17 * 50 * CELL_M2)),
        road.west: ("road", pytest.approx(18 * 50 * CELL_M2)),
    }


@pytest.mark.parametrize("kind", ["fn", "fp"])
def test_an_error_injected_on_a_side_street_of_a_generated_frame_is_named_by_that_way(
    tmp_path: Path, kind: str
) -> None:
    tile = open_map(write_town(tmp_path / "town.osm")).tile(TOWN_LAT, TOWN_LON, 400.0)
    f = street_frame(tile, "Sackgasse", kind)
    camera, labels, error, pose, way = f.camera, f.labels, f.error, f.pose, f.way_id
    result = FrameValidator(camera, camera.image_size).validate(labels, tile, pose)
    attribution = RoadAttributor(GRID).attribute(tile, pose, result.errors.fp, result.errors.fn)
    worst = attribution.worst_fn if kind == "fn" else attribution.worst_fp
    assert (worst.way_id, worst.name, worst.highway) == (way, "Sackgasse", "residential")
    area = worst.fn_m2 if kind == "fn" else worst.fp_m2
    assert area == pytest.approx(error.area_m2, rel=0.1)
    total = result.metrics.fn_area_m2 if kind == "fn" else result.metrics.fp_area_m2
    assert area >= 0.9 * total  # the injected patch is (nearly) all of that kind of error in the frame


def test_on_a_real_map_every_map_cell_finds_its_road(osm_dir: Path) -> None:
    tile = open_map(osm_dir / "darmstadt-luisenplatz.osm.pbf").tile(49.8728, 8.6512, 300.0)
    raster, attributor = FovRasterizer(GRID), RoadAttributor(GRID)
    seg = tile.segments
    none = np.zeros(GRID.shape, bool)
    rng = np.random.default_rng(3)
    for i in rng.choice(len(seg), 60, replace=False):
        x, y = (float(v) for v in 0.5 * (seg.start[i] + seg.end[i]))
        yaw = float(seg.yaw[i] + rng.uniform(-0.5, 0.5))
        map_road = raster.rasterize_local(tile, x, y, yaw)
        view = attributor.view(tile, x, y, yaw)
        result = attributor.attribute_view(view, none, map_road)
        assert all(r.way_id is not None for r in result.roads)
        assert sum(r.fn_m2 for r in result.roads) == pytest.approx(map_road.sum() * CELL_M2)
        ways = set(tile.way_ids[tile.query(raster.footprint(x, y, yaw))].tolist())
        assert {r.way_id for r in result.roads} <= ways


def test_the_validator_attributes_when_asked_with_the_same_metrics_and_names_roads_on_the_bev_overlay(
    tmp_path: Path,
) -> None:
    tile = open_map(write_town(tmp_path / "town.osm")).tile(TOWN_LAT, TOWN_LON, 400.0)
    f = street_frame(tile, "Sackgasse", "fn")
    camera, labels, pose, way = f.camera, f.labels, f.pose, f.way_id
    validator = FrameValidator(camera, camera.image_size)
    plain = validator.validate(labels, tile, pose, overlay=True)
    named = validator.validate(labels, tile, pose, overlay=True, attribution=True)
    assert plain.attribution is None
    assert named.metrics == plain.metrics and np.array_equal(named.map_road, plain.map_road)
    assert named.attribution == RoadAttributor(GRID).attribute(tile, pose, plain.errors.fp, plain.errors.fn)
    assert all(r.fn_at is None for r in validator.validate(labels, tile, pose, attribution=True).attribution.roads)
    worst = named.attribution.worst_fn
    assert worst.way_id == way and named.timing.attribution_ms > 0.0
    # The label box ("FN Sackgasse 23 m2", dark on light) sits on the FN region; without attribution it is pink.
    row, col = (int(round((v + 0.5) * 2)) for v in worst.fn_at)
    box = (slice(LEGEND_HEIGHT + row - 3, LEGEND_HEIGHT + row + 4), slice(col - 20, col + 21))
    assert (plain.bev_overlay[box] == palette.FALSE_NEGATIVE).all(axis=2).mean() > 0.5
    labelled = named.bev_overlay[box]
    assert not (labelled == palette.FALSE_NEGATIVE).all(axis=2).any()
    assert (labelled == palette.LEGEND_BACKGROUND).all(axis=2).mean() > 0.3
    assert (labelled.max(axis=2) < 100).any()  # ink
    differs = np.flatnonzero((named.bev_overlay != plain.bev_overlay).any(axis=(1, 2)))
    assert LEGEND_HEIGHT + row - 12 <= differs.min() and differs.max() <= LEGEND_HEIGHT + row + 12


def test_overlay_text_is_ascii_with_german_letters_spelled_out() -> None:
    assert ascii_text("Wilhelminenstraße") == "Wilhelminenstrasse"
    assert ascii_text("Öhringer Straße Süd") == "Oehringer Strasse Sued"
    assert ascii_text("Rue de l'Église, Zürich–Höngg") == "Rue de l'Eglise, ZuerichHoengg"  # the dash has no ASCII


def test_where_two_roads_windings_cancel_each_map_cell_keeps_its_road() -> None:
    # A bow-tie (one ring crossing itself: its lobes wind +1 and −1) over a plain road: where its
    # negative lobe lies on the road, the windings of all rings sum to zero, and the map raster
    # says no road there; every cell it does call road is still given a road.
    bow_tie = shapely.Polygon([(-10, 10), (10, 30), (10, 10), (-10, 30)])
    road = shapely.box(-2.0, 0.0, 2.0, 60.0)
    tile = make_tile([road, bow_tie])
    attributor, raster = RoadAttributor(GRID), FovRasterizer(GRID)
    view = attributor.view(tile, 0.0, 0.0, math.pi / 2)
    map_road = raster.rasterize_local(tile, 0.0, 0.0, math.pi / 2)
    lone = raster.rasterize_local(make_tile([road]), 0.0, 0.0, math.pi / 2)
    assert (lone & ~map_road).any()  # the cancelling is real
    result = attributor.attribute_view(view, np.zeros(GRID.shape, bool), map_road)
    assert sum(r.fn_m2 for r in result.roads) == pytest.approx(map_road.sum() * CELL_M2)


def test_counts_without_positions_are_those_with_positions(three_streets: MapTile) -> None:
    tile = three_streets
    pose = _pose(tile, 3.0, 17.0, 1.2)
    map_road = FovRasterizer(GRID).rasterize(tile, pose)
    rng = np.random.default_rng(5)
    fn = map_road & (rng.random(GRID.shape) < 0.3)
    fp = ~map_road & (rng.random(GRID.shape) < 0.3)
    attributor = RoadAttributor(GRID)
    counted = attributor.attribute(tile, pose, fp, fn)
    placed = attributor.attribute(tile, pose, fp, fn, positions=True)
    assert counted == placed and len(counted.roads) == 4
    assert all(r.fp_at is None and r.fn_at is None for r in counted.roads)


def test_the_worst_roads_are_the_first_of_the_top_ones_ties_included() -> None:
    roads = (
        RoadError(7, "", "", 2.0, 5.0),
        RoadError(3, "", "", 2.0, 5.0),
        RoadError(None, "", "", 2.0, 0.0),
        RoadError(9, "", "", 1.0, 0.0),
    )
    attribution = Attribution(roads)
    assert attribution.worst_fn is attribution.top_fn(1)[0] is roads[1]  # equal areas: the lower way id
    assert attribution.worst_fp is attribution.top_fp(1)[0] is roads[1]  # off-map last among equals
    assert Attribution((roads[3],)).worst_fn is None
