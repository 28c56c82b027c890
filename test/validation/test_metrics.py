"""Metrics against hand counts, undefined cases, why the occluder set matters, and the map-edge tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from _scenes import BUILDING, CAR, camera, make_tile, pose_at, render
from mapval_ros.validation.labels import NAME_TO_ID
from mapval_ros.validation.metrics import (
    GROUND_CELL,
    OCCLUDER_CELL,
    OUTSIDE,
    ROAD_CELL,
    BevFrame,
    EdgeTolerance,
    Metrics,
    cell_class_table,
)
from mapval_ros.validation.validator import FrameValidator

R, S, C, B, U = (NAME_TO_ID[name] for name in ("road", "sidewalk", "car", "building", "unlabeled"))


def _frame(labels: list[list[int]], occluders: str = "ground") -> BevFrame:
    return BevFrame(np.array(labels, dtype=np.uint8), cell_class_table(occluders), 0.25)


def test_counts_by_hand() -> None:
    frame = _frame([[R, R, R, S], [R, C, S, S], [U, R, B, S]])
    # Map: the left three columns.
    map_road = np.array([[1, 1, 1, 0], [1, 1, 1, 0], [1, 1, 1, 0]], dtype=bool)
    m = frame.score(map_road)
    # S_R = 5 road cells, all inside the map: TP 5, FP 0. Map cells: 9, minus unlabeled (1) = 8
    # evaluated; car and building occlude (ground set): FN = the sidewalk at (1, 2) only.
    assert (m.tp_cells, m.fp_cells, m.fn_cells) == (5, 0, 1)
    assert (m.map_cells, m.occluded_map_cells) == (8, 2)
    assert m.ios == 1.0 and m.iom == pytest.approx(5 / 6) and m.dice == pytest.approx(10 / 11)
    assert m.fn_area_m2 == pytest.approx(0.25) and m.visible_area_m2 == pytest.approx(9 * 0.25)
    assert frame.dice(map_road) == pytest.approx(m.dice)
    errors = frame.errors(map_road)
    assert np.flatnonzero(errors.fn).tolist() == [6] and not errors.fp.any() and errors.tp.sum() == 5
    # Shift the map one column right: road at column 0 becomes FP.
    shifted = np.roll(map_road, 1, axis=1)
    m2 = frame.score(shifted)
    assert (m2.tp_cells, m2.fp_cells) == (3, 2)
    assert m2.ios == pytest.approx(3 / 5)
    assert m2.fn_cells == 4  # sidewalk (0,3), (1,2), (1,3), (2,3)
    assert m2.dice == pytest.approx(2 * 3 / (2 * 3 + 2 + 4))
    # Under the paper's set the building is not an occluder: it counts as a false negative.
    paper = _frame([[R, R, R, S], [R, C, S, S], [U, R, B, S]], "paper").score(map_road)
    assert (paper.fn_cells, paper.occluded_map_cells) == (2, 1)


def test_cell_classes() -> None:
    ground, paper = cell_class_table("ground"), cell_class_table("paper")
    assert ground[R] == paper[R] == ROAD_CELL
    assert ground[S] == paper[S] == GROUND_CELL
    assert ground[C] == paper[C] == OCCLUDER_CELL
    assert ground[B] == OCCLUDER_CELL and paper[B] == GROUND_CELL
    assert ground[U] == ground[1] == ground[255] == OUTSIDE


def test_undefined_metrics_are_nan_with_a_reason() -> None:
    frame = _frame([[S, S], [C, U]])
    none = frame.score(np.zeros((2, 2), dtype=bool))
    assert math.isnan(none.ios) and math.isnan(none.iom) and math.isnan(none.dice)
    assert "IoS undefined" in none.note and "IoM undefined" in none.note and "dice undefined" in none.note
    only_map = frame.score(np.ones((2, 2), dtype=bool))
    assert math.isnan(only_map.ios) and only_map.iom == 0.0 and only_map.dice == 0.0
    assert only_map.note == "IoS undefined: no road in the segmentation's field of view"
    # The map road under the car only: occluded, so IoM is undefined, not 0.
    under_car = frame.score(np.array([[0, 0], [1, 0]], dtype=bool))
    assert math.isnan(under_car.iom) and under_car.occluded_map_cells == 1
    assert math.isnan(frame.dice(np.zeros((2, 2), dtype=bool)))
    assert Metrics.from_counts(3, 1, 0, 3, 0, 10, 1.0).note == ""


def test_default_occluder_set_keeps_a_building_corner_from_counting_as_false_negative() -> None:
    """A perfect segmentation of a junction whose side street starts behind a corner building.

    Warped to the ground, the building's pixels smear over the side street behind it.
    The ground-visibility set treats those cells as occluded; the paper's list
    (vehicles, humans, vegetation) does not, and reports them as missing road.
    """
    main = shapely.box(-3.5, -300, 3.5, 300)
    side = shapely.box(3.5, 20.0, 300, 27.0)  # to the east (right of a northbound car) at 20–27 m
    tile = make_tile([main, side])
    cam = camera(1024, 512)
    corner = (8.0, 19.0, -30.0, -5.0, 10.0, BUILDING)  # vehicle frame: 8–19 m ahead, 5–30 m right
    parked = (12.0, 16.5, 2.0, 3.8, 1.5, CAR)
    labels = render(cam, shapely.union(main, side), (0.0, 0.0, math.pi / 2), boxes=[corner, parked])
    pose = pose_at(tile, 0.0, 0.0, math.pi / 2)
    ground = FrameValidator(cam, cam.image_size, occluders="ground").validate(labels, tile, pose).metrics
    paper = FrameValidator(cam, cam.image_size, occluders="paper").validate(labels, tile, pose).metrics
    assert ground.iom > 0.98 and ground.ios > 0.98
    assert paper.ios == pytest.approx(ground.ios)
    assert paper.iom < ground.iom - 0.05
    assert paper.fn_area_m2 > 15.0 > 3.0 > ground.fn_area_m2


def _road_band(columns: slice, shape: tuple[int, int] = (50, 100)) -> np.ndarray:
    """Labels of road in ``columns`` (every row), sidewalk elsewhere."""
    labels = np.full(shape, S, dtype=np.uint8)
    labels[:, columns] = R
    return labels


def test_edge_tolerance_by_hand() -> None:
    """0.2 m cells; the map's road is columns 30–69 (8 m), 50 rows (10 m) long."""
    map_road = np.zeros((50, 100), dtype=bool)
    map_road[:, 30:70] = True
    table = cell_class_table()
    tolerance = EdgeTolerance(0.6, 0.2)  # 3 cells: a disk of radius 3 cells
    assert tolerance.kernel.shape == (7, 7) and tolerance.kernel.sum() == 29
    # The road seen 0.4 m (2 cells) to the right of the map: a 0.4 m FP strip on one side, FN on the other.
    shifted = BevFrame(_road_band(slice(32, 72)), table, 0.04)
    plain = shifted.score(map_road)
    assert (plain.tp_cells, plain.fp_cells, plain.fn_cells) == (1900, 100, 100)
    tolerant = shifted.score(map_road, tolerance.bands(map_road))
    assert (tolerant.tp_cells, tolerant.fp_cells, tolerant.fn_cells) == (1900, 0, 0)
    assert tolerant.ios == tolerant.iom == tolerant.dice == 1.0
    # A 3 m wide (15 cells), 2 m long (10 rows) blob of road beside the right edge: (3 - 0.6) m x 2 m counts.
    labels = _road_band(slice(30, 70))
    labels[10:20, 70:85] = R
    blob = BevFrame(labels, table, 0.04)
    assert blob.score(map_road).fp_area_m2 == pytest.approx(3.0 * 2.0)
    counted = blob.score(map_road, tolerance.bands(map_road))
    assert counted.fp_area_m2 == pytest.approx((3.0 - 0.6) * 2.0) and counted.fn_cells == 0
    errors = blob.errors(map_road, tolerance.bands(map_road))
    assert errors.fp.sum() == counted.fp_cells and errors.tp.sum() == counted.tp_cells == 2000
    assert np.flatnonzero(errors.fp.any(axis=0)).tolist() == list(range(73, 85))
    # A 3 m wide stretch of the lane not seen as road: FN but for 0.6 m along its edge with the seen sidewalk;
    # the grid's border is no map edge (the rows at the top and bottom keep their FN).
    missed = _road_band(slice(30, 70))
    missed[:, 30:45] = S
    gap = BevFrame(missed, table, 0.04).score(map_road, tolerance.bands(map_road))
    assert gap.fn_area_m2 == pytest.approx((3.0 - 0.6) * 10.0) and gap.fp_cells == 0


def test_edge_tolerance_on_a_rendered_frame() -> None:
    """A tolerance under half a cell counts what no tolerance counts; one of 1 m only removes error cells."""
    road = shapely.box(-3.5, -300, 3.5, 300)
    tile = make_tile([shapely.box(-2.7, -300, 4.3, 300)])  # the map 0.8 m beside the road
    cam = camera(1024, 512)
    labels = render(cam, road, (0.0, 0.0, math.pi / 2), boxes=[(12.0, 16.5, 2.0, 3.8, 1.5, CAR)])
    pose = pose_at(tile, 0.0, 0.0, math.pi / 2)
    plain = FrameValidator(cam, cam.image_size).validate(labels, tile, pose)
    assert plain.metrics.fp_area_m2 > 10.0 and plain.metrics.fn_area_m2 > 10.0
    assert (
        FrameValidator(cam, cam.image_size, edge_tolerance=0.09).validate(labels, tile, pose).metrics == plain.metrics
    )
    wide = FrameValidator(cam, cam.image_size, edge_tolerance=1.0).validate(labels, tile, pose)
    m = wide.metrics
    assert m.tp_cells == plain.metrics.tp_cells and m.map_cells == plain.metrics.map_cells
    assert m.fp_area_m2 < 0.1 * plain.metrics.fp_area_m2 and m.fn_area_m2 < 0.1 * plain.metrics.fn_area_m2
    assert (wide.errors.fp.sum(), wide.errors.fn.sum()) == (m.fp_cells, m.fn_cells)
    assert not (wide.errors.fp & ~plain.errors.fp).any() and not (wide.errors.fn & ~plain.errors.fn).any()


def test_edge_tolerance_refuses_a_negative_one() -> None:
    with pytest.raises(ValueError, match="edge tolerance"):
        EdgeTolerance(-0.5, 0.2)
