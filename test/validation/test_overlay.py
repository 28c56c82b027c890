"""Overlays: the paper's colours where the error regions are, the map darkened, scale and ego marker."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from _scenes import EGO, ROAD, SIDEWALK, camera, make_tile, pose_at, render
from mapval_ros.validation import palette
from mapval_ros.validation.labels import NAME_TO_ID, PALETTE
from mapval_ros.validation.overlay import LEGEND_HEIGHT, legend_labels
from mapval_ros.validation.validator import FrameValidator

TERRAIN = NAME_TO_ID["terrain"]
ROADS = [shapely.box(-3.5, -300, 3.5, 300)]
POSE = (0.3, 0.0, math.pi / 2)


@pytest.fixture(scope="module")
def result():
    tile = make_tile(ROADS)
    cam = camera(1024, 512)
    labels = render(cam, ROADS[0], POSE)
    labels[480:] = EGO
    u, v = np.meshgrid(np.arange(1024.0), np.arange(512.0))
    x, y, down = cam.ground_points(u, v)
    labels[down & (x > 14) & (x < 20) & (y > 4.3) & (y < 6.3) & (labels == SIDEWALK)] = ROAD  # FP patch, left
    labels[down & (x > 20) & (x < 28) & (y > -3.0) & (y < -0.5) & (labels == ROAD)] = TERRAIN  # FN patch, right
    validator = FrameValidator(cam, cam.image_size)
    rgb = np.full((1024, 2048, 3), 90, dtype=np.uint8)  # a camera image at full size, labels at half
    out = validator.validate(labels, tile, pose_at(tile, *POSE), overlay=True, camera_overlay=True, rgb=rgb)
    return validator, out, rgb


def test_bev_overlay_colours_and_geometry(result, tmp_path: Path) -> None:
    validator, out, _ = result
    image = out.bev_overlay
    grid, scale, legend = validator.grid, 2, LEGEND_HEIGHT
    body = image[legend : legend + grid.rows * scale]
    assert body.shape[:2] == (grid.rows * scale, grid.cols * scale)
    cells = body[::scale, ::scale]
    fp, fn = out.errors.fp, out.errors.fn
    assert fp.sum() * grid.cell_area == pytest.approx(12.0, rel=0.15)
    assert fn.sum() * grid.cell_area == pytest.approx(20.0, rel=0.15)
    # Error cells carry the paper's colours; their outermost cells carry the dark outline.
    inner_fp = cv2.erode(fp.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
    inner_fn = cv2.erode(fn.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
    assert inner_fp.sum() > 0.5 * fp.sum() and inner_fn.sum() > 0.5 * fn.sum()
    assert np.all(cells[inner_fp] == palette.FALSE_POSITIVE) and np.all(cells[inner_fn] == palette.FALSE_NEGATIVE)
    assert np.all(np.isin(cells[fp].reshape(-1, 3) @ [65536, 256, 1], [0xFF4500, 0x141414]))
    # FP is on the left of the BEV, FN on the right, as in the vehicle frame.
    assert np.flatnonzero(fp.any(axis=0)).max() < grid.cols // 2 < np.flatnonzero(fn.any(axis=0)).min()
    # Map road (translucent black) is darker than the same label off the map; unseen cells are grey.
    tp = out.errors.tp
    road_on_map = cells[tp].astype(int).sum(axis=1).mean()
    road_colour_light = palette.washed_out(np.array([128, 64, 128])).astype(float)
    assert road_on_map == pytest.approx(road_colour_light.sum() * (1 - palette.MAP_ROAD_ALPHA), rel=0.02)
    unseen = ~validator.visible & ~out.map_road
    unseen[-12:] = False  # the scale bar is drawn over the bottom rows
    assert np.all(cells[unseen] == palette.NOT_VISIBLE)
    # Ego marker below the grid on the centre line; a 10 m scale bar (100 px at 0.2 m × 2) in ink.
    margin = image[legend + grid.rows * scale :]
    ink = np.all(margin == palette.INK, axis=2)
    assert ink.any() and abs(np.flatnonzero(ink.any(axis=0)).mean() - grid.cols) < 2
    bar_row = body[grid.rows * scale - 8]
    bar = np.flatnonzero(np.all(bar_row == palette.INK, axis=1))
    assert bar.max() - bar.min() == pytest.approx(10.0 / grid.cell * scale, abs=2)  # ends are 2 px thick
    path = tmp_path / "bev.png"
    assert cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    assert np.array_equal(cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB), image)


def test_camera_overlay_marks_the_error_pixels(result) -> None:
    validator, out, rgb = result
    image = out.camera_overlay
    assert image.shape == rgb.shape
    expected_fp = np.rint(90 * (1 - palette.ERROR_ALPHA) + palette.ERROR_ALPHA * np.array(palette.FALSE_POSITIVE))
    expected_fn = np.rint(90 * (1 - palette.ERROR_ALPHA) + palette.ERROR_ALPHA * np.array(palette.FALSE_NEGATIVE))
    is_fp = np.all(np.abs(image.astype(int) - expected_fp) <= 1, axis=2)
    is_fn = np.all(np.abs(image.astype(int) - expected_fn) <= 1, axis=2)
    cam = validator.camera
    # The FP patch (14–20 m ahead, 4.3–6.3 m left) and the FN patch project where the camera sees them.
    for mask, centre in ((is_fp, (17.0, 5.3)), (is_fn, (24.0, -1.75))):
        assert mask.sum() > 500
        u, v, _ = cam.project(np.array([[centre[0], centre[1], 0.0]]))
        vs, us = np.nonzero(mask)
        assert abs(np.median(us) / 2 - u[0]) < 25 and abs(np.median(vs) / 2 - v[0]) < 10
    # Pixels of the image away from the errors, outline and text keep the camera image.
    untouched = ~(is_fp | is_fn)
    untouched[:80] = False
    assert np.mean(np.all(image[untouched] == 90, axis=1)) > 0.97


def test_bev_legend_keys_the_label_colours_in_view_and_shows_fractions(result) -> None:
    """The washed-out label colours under the errors are keyed (road, sidewalk, terrain here), beside FP, FN, map
    road and not seen; the metrics read as fractions, like the node's status and the demo's console."""
    validator, out, _ = result
    image = out.bev_overlay
    legend = image[:LEGEND_HEIGHT]
    shown = legend_labels(out.frame.labels, validator.visible)
    assert set(shown[:3]) == {ROAD, SIDEWALK, TERRAIN}, shown

    def has_key(colour) -> bool:
        block = np.all(legend == np.asarray(colour, dtype=np.uint8), axis=2).view(np.uint8)
        return cv2.erode(block, np.ones((9, 9), np.uint8)).any()  # a filled key, not a stray pixel

    for label in (ROAD, SIDEWALK, TERRAIN):
        assert has_key(palette.washed_out(np.array(PALETTE[label]))), label
    for colour in (palette.FALSE_POSITIVE, palette.FALSE_NEGATIVE, palette.MAP_ROAD_KEY, palette.NOT_VISIBLE):
        assert has_key(colour), colour
    m = out.metrics
    expected = np.zeros((LEGEND_HEIGHT, image.shape[1], 3), np.uint8)
    expected[:] = palette.LEGEND_BACKGROUND
    cv2.putText(
        expected,
        f"IoS {m.ios:.3f}, IoM {m.iom:.3f}, dice {m.dice:.3f}",
        (6, 52),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        palette.INK,
        1,
        cv2.LINE_AA,
    )
    np.testing.assert_array_equal(legend[40:], expected[40:])
