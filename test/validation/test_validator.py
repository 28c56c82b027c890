"""FrameValidator on hand-built scenes (true pose, parked cars, injected FP/FN) and the real pseudo GT."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from _scenes import CAR, EGO, ROAD, SIDEWALK, camera, make_tile, pose_at, render
from mapval_ros.errors import DatasetError
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.camera import CameraModel
from mapval_ros.validation.labels import NAME_TO_ID, decode_labels
from mapval_ros.validation.roi import Roi
from mapval_ros.validation.validator import FrameValidator

TERRAIN = NAME_TO_ID["terrain"]
MAIN = shapely.box(-3.5, -300, 3.4, 300)
SIDE = shapely.box(3.4, 24.0, 300, 30.5)
POSE = (0.55, -3.0, math.pi / 2 + 0.03)  # local x, y, yaw: northbound, slightly right of centre


@pytest.fixture(scope="module")
def scene():
    tile = make_tile([MAIN, SIDE])
    cam = camera(1024, 512)
    labels = render(cam, shapely.union(MAIN, SIDE), POSE)
    labels[470:] = EGO  # a hood across the bottom rows
    validator = FrameValidator(cam, cam.image_size)
    pose = pose_at(tile, *POSE)
    return tile, cam, labels, validator, pose


def _ground_xy(cam: CameraModel):
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    return cam.ground_points(u, v)


def test_true_pose_scores_high_and_a_wrong_pose_does_not(scene) -> None:
    tile, cam, labels, validator, pose = scene
    result = validator.validate(labels, tile, pose)
    m = result.metrics
    assert m.dice >= 0.95 and m.ios >= 0.95 and m.iom >= 0.95 and m.note == ""
    assert m.fp_area_m2 < 0.05 * m.tp_area_m2 and m.fn_area_m2 < 0.05 * m.tp_area_m2
    assert 300 < m.visible_area_m2 < 900
    shifted = pose_at(tile, POSE[0] + 3.0, POSE[1], POSE[2])
    assert validator.validate(labels, tile, shifted).metrics.dice < 0.8
    east = pose_at(tile, POSE[0], POSE[1], 0.0)  # heading east, the road crosses: nothing matches
    assert validator.validate(labels, tile, east).metrics.dice < 0.5
    t = result.timing
    assert min(t.warp_ms, t.raster_ms, t.metrics_ms) > 0 and t.overlay_ms < 1.0
    assert result.bev_overlay is None and result.camera_overlay is None
    # The reusable frame scores any raster the same way validate does.
    frame = validator.bev_frame(labels)
    assert frame.score(validator.map_road(tile, pose)) == m
    assert frame.dice(validator.map_road(tile, pose)) == pytest.approx(m.dice)


def test_parked_cars_on_the_road_do_not_lower_iom(scene) -> None:
    tile, cam, labels, validator, pose = scene
    clean = validator.validate(labels, tile, pose).metrics
    cars = [(11.0, 15.5, 1.2, 3.0, 1.5, CAR), (18.0, 22.5, 1.4, 3.2, 1.5, CAR), (14.0, 18.5, -3.2, -1.4, 1.5, CAR)]
    parked = render(cam, shapely.union(MAIN, SIDE), POSE, boxes=cars)
    parked[470:] = EGO
    m = validator.validate(parked, tile, pose).metrics
    assert m.occluded_map_cells * m.cell_area > 40.0
    assert m.iom >= clean.iom - 0.005
    assert m.ios >= clean.ios - 0.005


def test_injected_false_positive_lowers_ios_by_its_area_ratio(scene) -> None:
    tile, cam, labels, validator, pose = scene
    clean = validator.validate(labels, tile, pose).metrics
    x, y, down = _ground_xy(cam)
    patch = down & (x > 15.05) & (x < 23.05) & (y > 4.05) & (y < 6.05) & (labels == SIDEWALK)
    injected_m2 = 8.0 * 2.0
    wrong = labels.copy()
    wrong[patch] = ROAD
    m = validator.validate(wrong, tile, pose).metrics
    expected = clean.tp_area_m2 / (clean.tp_area_m2 + clean.fp_area_m2 + injected_m2)
    assert m.ios == pytest.approx(expected, abs=0.02)
    assert m.fp_area_m2 - clean.fp_area_m2 == pytest.approx(injected_m2, rel=0.1)
    assert m.iom == pytest.approx(clean.iom, abs=0.005)


def test_injected_false_negative_lowers_iom_by_its_area_ratio(scene) -> None:
    tile, cam, labels, validator, pose = scene
    clean = validator.validate(labels, tile, pose).metrics
    x, y, down = _ground_xy(cam)
    patch = down & (x > 18.05) & (x < 27.05) & (y > -2.95) & (y < 0.05) & (labels == ROAD)
    injected_m2 = 9.0 * 3.0
    wrong = labels.copy()
    wrong[patch] = TERRAIN
    m = validator.validate(wrong, tile, pose).metrics
    expected = (clean.tp_area_m2 - injected_m2) / (clean.tp_area_m2 + clean.fn_area_m2)
    assert m.iom == pytest.approx(expected, abs=0.02)
    assert m.fn_area_m2 - clean.fn_area_m2 == pytest.approx(injected_m2, rel=0.1)
    assert m.ios == pytest.approx(clean.ios, abs=0.005)


def test_full_resolution_with_roi_and_overlays(scene) -> None:
    tile, _, _, _, pose = scene
    cam = camera()
    labels = render(cam, shapely.union(MAIN, SIDE), POSE)
    labels[940:] = CAR  # a network without an ego class labels the hood as car...
    roi = Roi.from_rows(cam.image_size, 0, 930)  # ...so the ROI cuts it off
    validator = FrameValidator(cam, cam.image_size, roi=roi)
    result = validator.validate(labels, tile, pose, overlay=True, camera_overlay=True)
    assert result.metrics.dice >= 0.95
    assert result.bev_overlay.dtype == np.uint8 and result.bev_overlay.shape[2] == 3
    assert result.camera_overlay.shape == (1024, 2048, 3)
    assert result.camera_overlay[950:].max() <= 128 < result.camera_overlay[800:900].max()  # outside the ROI: dimmed
    assert result.timing.overlay_ms > 0
    with pytest.raises(DatasetError):
        validator.validate(labels[::2, ::2].copy(), tile, pose)
    with pytest.raises(DatasetError):
        validator.validate(labels.astype(np.int32), tile, pose)


def test_pseudo_ground_truth_validates_with_scaled_intrinsics(cityscapes_dir: Path) -> None:
    """frankfurt_000000_000294 at 256×128, with aachen's calibration (no frankfurt camera JSON here).

    The 256×128 labels with intrinsics scaled by 1/8 must give the same BEV as the same
    labels blown up to 2048×1024 with the original intrinsics; then the frame validates
    against a straight road ahead (its true map is unknown: no GPS for this frame).
    """
    base = cityscapes_dir / "pseudo_gtFine" / "gtFine" / "val" / "frankfurt"
    ids_path = base / "frankfurt_000000_000294_gtFine_labelIds.png"
    calib = cityscapes_dir / "camera" / "aachen_000001_000019_camera.json"
    if not ids_path.is_file() or not calib.is_file():
        pytest.skip("pseudo ground truth or aachen calibration not present")
    small = decode_labels(cv2.imread(str(ids_path), cv2.IMREAD_UNCHANGED), "labelIds")
    train = decode_labels(
        cv2.imread(str(base / "frankfurt_000000_000294_gtFine_labelTrainIds.png"), cv2.IMREAD_UNCHANGED), "trainIds"
    )
    # The two files were downscaled separately: a few dozen edge pixels differ.
    assert small.shape == (128, 256) and np.count_nonzero((small == ROAD) != (train == ROAD)) < 0.002 * small.size
    cam = CameraModel.from_json(calib)
    grid = BevGrid()
    low = FrameValidator(cam, (256, 128), grid)
    assert low.camera.fx == pytest.approx(cam.fx / 8)
    high = FrameValidator(cam, (2048, 1024), grid)
    big = cv2.resize(small, (2048, 1024), interpolation=cv2.INTER_NEAREST)
    a, b = low.bev_frame(small), high.bev_frame(big)
    both = a.evaluated | b.evaluated
    assert np.count_nonzero(a.labels[both] == b.labels[both]) / np.count_nonzero(both) > 0.97
    tile = make_tile([shapely.box(-4.0, -300, 4.0, 300)])
    m = low.validate(small, tile, pose_at(tile, 0.0, 0.0, math.pi / 2)).metrics
    assert m.note == "" and 0.6 < m.dice <= 1.0 and m.ios > 0.6
    assert 0.5 * high.bev_frame(big).visible_ground_cells < m.visible_ground_cells


def test_one_map_view_scores_the_labels_of_any_validator_of_its_grid(scene) -> None:
    """A study frame's ground truth and prediction (here of two image sizes) are scored against one map raster: the
    same metrics, errors and roads as each rasterising the map itself; the view's arrays outlive later calls."""
    tile, cam, labels, _, pose = scene
    small = cam.scaled(512, 256)
    full, half = (FrameValidator(c, c.image_size, edge_tolerance=1.0) for c in (cam, small))
    half_labels = cv2.resize(labels, small.image_size, interpolation=cv2.INTER_NEAREST)
    view = full.map_view(tile, pose)
    full.validate(labels, tile, pose_at(tile, POSE[0] + 2.0, POSE[1], POSE[2]))  # the scratch bands overwritten
    for validator, image in ((full, labels), (half, half_labels)):
        alone = validator.validate(image, tile, pose, attribution=True)
        shared = validator.validate(image, tile, pose, attribution=True, map_view=view)
        assert shared.metrics == alone.metrics and shared.attribution == alone.attribution
        assert np.array_equal(shared.map_road, alone.map_road)
        for mask in ("tp", "fp", "fn"):
            assert np.array_equal(getattr(shared.errors, mask), getattr(alone.errors, mask))
    with pytest.raises(ValueError, match="another tile or pose"):
        full.validate(labels, tile, pose_at(tile, POSE[0] + 2.0, POSE[1], POSE[2]), map_view=view)
    with pytest.raises(ValueError, match="edge tolerance"):
        FrameValidator(cam, cam.image_size).validate(labels, tile, pose, map_view=view)


def test_a_tiles_rings_are_flattened_once_for_the_map_raster_and_the_roads(scene, monkeypatch) -> None:
    from mapval_ros.validation import fov

    tile, cam, labels, _, pose = scene
    flattened: list[object] = []
    of = fov._FlatTile.of
    monkeypatch.setattr(fov._FlatTile, "of", classmethod(lambda cls, t: flattened.append(t) or of(t)))
    validator = FrameValidator(cam, cam.image_size)
    result = validator.validate(labels, tile, pose, attribution=True)
    assert result.attribution.roads and flattened == [tile]
