"""BEV grid conventions and the image→grid warp against hand-worked scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from _scenes import ROAD, SIDEWALK, camera, render
from mapval_ros.errors import ConfigError, DatasetError
from mapval_ros.validation.bev import BevGrid, BevWarp
from mapval_ros.validation.roi import Roi


def test_grid_geometry() -> None:
    grid = BevGrid()
    assert grid.shape == (175, 180) and grid.cell_area == pytest.approx(0.04)
    x, y = grid.centres()
    assert (x[0, 0], y[0, 0]) == pytest.approx((39.9, 17.9))
    assert (x[-1, -1], y[-1, -1]) == pytest.approx((5.1, -17.9))
    col, row = grid.to_pixel(x, y)
    assert np.allclose(col, np.arange(180)[None, :]) and np.allclose(row, np.arange(175)[:, None])
    assert BevGrid.parse("3,30,10,0.25") == BevGrid(3.0, 30.0, 10.0, 0.25)
    for bad in ("3,30,10", "a,b,c,d", "30,3,10,0.2", "0,10,5,0", "0,10,5,0.3", "0,1e5,1e5,0.01"):
        with pytest.raises(ConfigError):
            BevGrid.parse(bad)


def test_straight_road_width_in_bev_matches_truth() -> None:
    # Vehicle on a 7 m road heading north, 1.05 m right of its centre line; camera 1.22 m up.
    cam = camera()
    road = shapely.box(-3.5, -500, 3.5, 500)
    labels = render(cam, road, (1.05, 0.0, math.pi / 2))
    warp = BevWarp(cam, cam.image_size)
    bev = warp.warp(labels)
    assert bev.shape == warp.grid.shape and bev.dtype == np.uint8
    x, y = warp.grid.centres()
    whole = (warp.visible | (y < -2.7) | (y > 4.8)).all(axis=1)  # rows that see the road's full width
    assert whole.sum() > 140
    for i in np.flatnonzero(whole):
        cols = np.flatnonzero((bev[i] == ROAD) & warp.visible[i])
        width = len(cols) * warp.grid.cell
        assert abs(width - 7.0) <= warp.grid.cell + 1e-9, (x[i, 0], width)
        # Seen from 1.05 m east of the centre line the road spans y ∈ (−2.45, 4.55): each edge lies
        # between the outermost road cell centre and the next (plus a pixel's 2 cm at 38 m).
        lo, hi, cell = y[i, cols].min(), y[i, cols].max(), warp.grid.cell
        assert lo - cell - 0.02 <= -2.45 <= lo + 0.02 and hi - 0.02 <= 4.55 <= hi + cell + 0.02
    assert np.all(bev[~warp.visible] == 0)
    assert set(np.unique(bev[warp.visible]).tolist()) <= {ROAD, SIDEWALK}


def test_visibility_is_the_camera_wedge() -> None:
    cam = camera()
    warp = BevWarp(cam, cam.image_size)
    x, y = warp.grid.centres()
    # Near the car the bottom image row hides the first 6.3 m; the wedge widens to ±17.8 m at 40 m.
    assert not warp.visible[x < 6.0].any()
    assert warp.visible[(x > 7) & (np.abs(y) < 1)].all()
    half = 0.45 * (x - cam.x)  # tan(24.4°) ≈ 1024 / 2262
    assert warp.visible[(x > 8) & (np.abs(y - cam.y) < half - 0.5)].all()
    assert not warp.visible[(np.abs(y - cam.y) > half + 1.0)].any()


def test_roi_and_scaled_masks() -> None:
    cam = camera()
    full = BevWarp(cam, (2048, 1024))
    hood = Roi.from_rows((2048, 1024), top=0, bottom=800)  # drop the bottom 224 rows (hood)
    cut = BevWarp(cam, (1024, 512), roi=hood)
    x, _ = full.grid.centres()
    near = cam.ground_points(np.array([cam.u0]), np.array([799.5]))[0][0]  # ground seen at row 800
    assert not cut.visible[x < near - 0.3].any()
    assert (cut.visible <= full.visible).all()
    assert cut.visible[x > near + 0.5].sum() == pytest.approx(full.visible[x > near + 0.5].sum(), rel=0.01)
    with pytest.raises(DatasetError):
        cut.warp(np.zeros((1024, 2048), dtype=np.uint8))
    with pytest.raises(ConfigError):
        Roi.from_rows((2048, 1024), top=900, bottom=100)
    with pytest.raises(ConfigError):
        Roi.from_mask(np.zeros((4, 4), dtype=np.uint8))


def test_roi_from_png(tmp_path) -> None:
    import cv2

    mask = np.zeros((1024, 2048), dtype=np.uint8)
    mask[:850] = 255
    path = tmp_path / "roi.png"
    cv2.imwrite(str(path), mask)
    roi = Roi.from_mask(path)
    assert (
        roi.image_size == (2048, 1024) and roi.resized(1024, 512)[:425].all() and not roi.resized(1024, 512)[425:].any()
    )
    with pytest.raises(ConfigError):
        Roi.from_mask(tmp_path / "absent.png")


def test_to_image_draws_cells_back_into_the_camera() -> None:
    cam = camera(1024, 512)
    warp = BevWarp(cam, cam.image_size)
    values = np.zeros(warp.grid.shape, dtype=np.uint8)
    x, y = warp.grid.centres()
    values[(x > 19.9) & (x < 20.1) & (np.abs(y) < 1.0)] = 5
    image = warp.to_image(values)
    vs, us = np.nonzero(image == 5)
    u, v, _ = cam.project(np.array([[20.0, 0.0, 0.0]]))
    assert abs(vs.mean() - v[0]) < 1.0 and abs(us.mean() - u[0]) < 2.0
    assert image.shape == (512, 1024) and not image[: int(cam.horizon_row(cam.u0))].any()
