"""Metrics against hand counts, undefined cases, and why the occluder set matters."""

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
