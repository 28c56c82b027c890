"""Localization correction: the paper's grid search and the dense search on generated scenes.

Scenes are ray-cast by ``mapval synth`` (ground-truth labels at 1024×512) over a
real OSM extract and over the generated town, once per module, without noise;
each test draws its own seeded GPS noise around the true poses, so one set of
scenes serves every noise level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from _osm import CROSSROADS, local_roads
from mapval_ros.dataset import CityscapesDataset, read_label_png
from mapval_ros.geo import GeoPose
from mapval_ros.localize import DenseSearch, grid_search
from mapval_ros.localize.correlation import Correlator
from mapval_ros.localize.result import EMPTY_SEGMENTATION, NO_ROAD_IN_RADIUS, TILE_TOO_SMALL
from mapval_ros.localize.search import along_across
from mapval_ros.map import open_map
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.raycast import render
from mapval_ros.synth.truth import read_truth
from mapval_ros.synth.world import GroundRaster, Pose2D
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel
from mapval_ros.validation.labels import NAME_TO_ID
from mapval_ros.validation.metrics import BevFrame
from mapval_ros.validation.validator import FrameValidator

SIZE = (1024, 512)
RADIUS = 15.0
SIDEWALK = NAME_TO_ID["sidewalk"]


@dataclass
class Scene:
    name: str
    labels: np.ndarray
    frame: BevFrame
    tile: object
    true: GeoPose


def _scenes(root, map_path, frames, seed):
    synthesize(root, map_path, frames=frames, seed=seed, size=SIZE)
    truths = read_truth(root)
    source = open_map(map_path if map_path is not None else root / "town.osm")
    scenes = []
    for ref in CityscapesDataset(root).frames("val"):
        labels = read_label_png(ref.label_ids)
        truth = truths[ref.name]
        true = GeoPose.from_compass(truth["true_lat"], truth["true_lon"], truth["true_heading_deg"])
        scenes.append((ref.name, labels, source.tile(true.lat, true.lon, 120.0), true))
    return scenes


@pytest.fixture(scope="module")
def validator():
    return FrameValidator(CameraModel.from_json(EXAMPLE_CALIBRATION), SIZE)


@pytest.fixture(scope="module")
def dense(validator):
    return DenseSearch(validator, RADIUS)


@pytest.fixture(scope="module")
def scenes(osm_dir, tmp_path_factory, validator):
    """20 frames on a real Darmstadt extract and 12 in the generated town."""
    raw = _scenes(tmp_path_factory.mktemp("real"), osm_dir / "darmstadt-komponistenviertel.osm.pbf", 20, 3)
    raw += _scenes(tmp_path_factory.mktemp("town"), None, 12, 4)
    return [Scene(name, labels, validator.bev_frame(labels), tile, true) for name, labels, tile, true in raw]


def _noisy(scene: Scene, rng: np.random.Generator, sigma_m: float, sigma_deg: float) -> GeoPose:
    x, y = scene.tile.to_local(scene.true.lat, scene.true.lon)
    east, north = rng.normal(0.0, sigma_m, 2) if sigma_m else (0.0, 0.0)
    lat, lon = scene.tile.frame.to_geodetic(float(x) + east, float(y) + north)
    turn = math.radians(rng.normal(0.0, sigma_deg)) if sigma_deg else 0.0
    return GeoPose(float(lat), float(lon), scene.true.yaw + turn)


def _correct(method, validator, dense, scene, gps):
    if method == "grid":
        return grid_search(validator, scene.frame, scene.tile, gps, RADIUS)
    return dense(scene.frame, scene.tile, gps)


def _errors(scene: Scene, result) -> tuple[float, float]:
    """(along, across) error of the corrected position against the true one, along the true heading."""
    tx, ty = scene.tile.to_local(scene.true.lat, scene.true.lon)
    x, y = scene.tile.to_local(result.pose.lat, result.pose.lon)
    along, across = along_across(float(x - tx), float(y - ty), scene.true.yaw)
    return float(along), float(across)


def test_dense_correlation_is_the_validators_dice(validator, dense, scenes):
    """Every shift's correlation score equals BevFrame.dice of the map rasterised at the shifted pose."""
    scene = scenes[0]
    grid = validator.grid
    margin = 3
    window = dense.window  # the BEV grid plus 3 cells each side
    correlator = Correlator(window.grid.shape, grid.shape)
    x0, y0 = (float(v) for v in scene.tile.to_local(scene.true.lat, scene.true.lon))
    x0 += 0.7
    yaw = scene.true.yaw + math.radians(1.3)
    from mapval_ros.localize.search import search_area

    area = search_area(scene.tile, scene.true, RADIUS, validator.raster)
    big = window.rasterize_rings(area.rings, x0, y0, yaw)
    spectrum = correlator.spectrum(big.view(np.uint8))
    tp = correlator.correlate(spectrum, correlator.spectrum(scene.frame.road.view(np.uint8)))
    counted = correlator.correlate(spectrum, correlator.spectrum(scene.frame.unoccluded.view(np.uint8)))
    dice = 2 * tp / (scene.frame.road_cells + counted)
    c, s = math.cos(yaw), math.sin(yaw)
    for u in range(2 * margin + 1):
        for v in range(2 * margin + 1):
            dx, dy = (margin - u) * grid.cell, (margin - v) * grid.cell
            pose = area.pose(x0 + c * dx - s * dy, y0 + s * dx + c * dy, yaw)
            assert dice[u, v] == pytest.approx(
                validator.validate(scene.labels, scene.tile, pose).metrics.dice, abs=1e-5
            )


@pytest.mark.parametrize("method", ["grid", "dense"])
def test_gps_noise_3m_is_corrected(method, validator, dense, scenes):
    rng = np.random.default_rng(11)
    along, across, better = [], [], []
    for scene in scenes:
        gps = _noisy(scene, rng, 3.0, 2.0)
        result = _correct(method, validator, dense, scene, gps)
        assert result.corrected, result.reason
        # The reported dice is the validator's at the reported pose.
        assert result.dice_after == pytest.approx(
            validator.validate(scene.labels, scene.tile, result.pose).metrics.dice, abs=1e-9
        )
        a, c = _errors(scene, result)
        along.append(abs(a))
        across.append(abs(c))
        better.append(result.dice_after >= result.dice_before)
    print(
        f"\n{method}, σ 3 m / 2°, {len(scenes)} frames: across-road error median {np.median(across):.3f} m "
        f"(p90 {np.percentile(across, 90):.3f}), along-road median {np.median(along):.2f} m "
        f"(p90 {np.percentile(along, 90):.2f}); dice after ≥ before in {np.mean(better):.0%}"
    )
    assert len(scenes) >= 30
    assert np.median(across) <= 0.5
    assert np.mean(better) >= 0.95


@pytest.mark.parametrize("method", ["grid", "dense"])
def test_cityscapes_like_gps_beats_the_paper(method, validator, dense, scenes):
    rng = np.random.default_rng(12)
    before, after = [], []
    for scene in scenes:
        result = _correct(method, validator, dense, scene, _noisy(scene, rng, 5.0, 4.0))
        before.append(result.dice_before)
        after.append(result.dice_after)
    print(
        f"\n{method}, σ 5 m / 4°: dice {np.mean(before):.2f} ± {np.std(before):.2f} before, "
        f"{np.mean(after):.3f} ± {np.std(after):.3f} after (paper: 0.50 ± 0.28, 0.88 ± 0.11)"
    )
    assert np.mean(before) < 0.7  # the noise does ruin the fit at the GPS pose
    assert np.mean(after) > 0.88 and np.std(after) < 0.11


def test_no_noise_dense_keeps_the_pose(dense, scenes):
    for scene in scenes:
        result = dense(scene.frame, scene.tile, scene.true)
        assert result.corrected
        assert result.shift_m < 0.3, scene.name
        assert result.dice_after >= result.dice_before


def test_no_noise_grid_moves_mostly_along_the_road(validator, scenes):
    """The grid has no candidate at the GPS pose: it moves to the best pose of its lattice on the roads.

    Across the road that is close to the true pose; along it (and on curves, where the lattice's heading is a
    neighbouring segment's) the paper's method moves a correct pose: the README reports it.
    """
    along, across = [], []
    for scene in scenes:
        result = grid_search(validator, scene.frame, scene.tile, scene.true, RADIUS)
        a, c = _errors(scene, result)
        along.append(abs(a))
        across.append(abs(c))
    print(
        f"\ngrid without noise: moved along the road by {np.median(along):.2f} m (median, max {max(along):.2f}), "
        f"across by {np.median(across):.3f} m (max {max(across):.2f})"
    )
    assert np.median(across) < 0.3


# --- hand-made roads: a straight street and a crossroads -------------------------------------------------


def _osm(tmp_path, lat, lon, cross: bool):
    """A 600 m north-south street 8 m wide through (lat, lon); with ``cross`` an east-west one crossing it."""
    path = tmp_path / ("cross.osm" if cross else "straight.osm")
    local_roads(path, lat, lon, CROSSROADS, [[1, 2, 3]] + ([[4, 2, 5]] if cross else []), 8)
    return open_map(path).tile(lat, lon, 400.0)


def _render(validator, tile, x, y, yaw):
    raster = GroundRaster(tile, x, y)
    frame = render(validator.camera, raster, [], Pose2D(x, y, yaw), np.random.default_rng(0))
    lat, lon = tile.frame.to_geodetic(x, y)
    return frame.labels, GeoPose(float(lat), float(lon), yaw)


@pytest.fixture(scope="module")
def handmade(tmp_path_factory, validator):
    tmp = tmp_path_factory.mktemp("roads")
    lat, lon = 49.87, 8.65
    straight = _osm(tmp, lat, lon, cross=False)
    cross = _osm(tmp, lat, lon, cross=True)
    # Driving north on the right half, 20 m before the crossing (the camera sees it 5–40 m ahead).
    s_labels, s_true = _render(validator, straight, 2.0, -20.0, math.pi / 2)
    c_labels, c_true = _render(validator, cross, 2.0, -20.0, math.pi / 2)
    return {"straight": (straight, s_labels, s_true), "cross": (cross, c_labels, c_true)}


def _shifted(tile, pose: GeoPose, east: float, north: float) -> GeoPose:
    x, y = tile.to_local(pose.lat, pose.lon)
    lat, lon = tile.frame.to_geodetic(float(x) + east, float(y) + north)
    return GeoPose(float(lat), float(lon), pose.yaw)


@pytest.mark.parametrize("method", ["grid", "dense"])
def test_confidence_is_low_along_a_straight_road(method, validator, dense, handmade):
    margins = {}
    for kind, (tile, labels, true) in handmade.items():
        result = _correct(
            method,
            validator,
            dense,
            Scene(kind, labels, validator.bev_frame(labels), tile, true),
            _shifted(tile, true, 1.5, 4.0),
        )
        assert result.corrected
        margins[kind] = result
    straight, cross = margins["straight"], margins["cross"]
    # Across a street the fit is sharp either way; along a straight street it is flat, at a crossing it is not.
    assert straight.confidence_across > 0.05 and cross.confidence_across > 0.05
    assert straight.confidence_along < 0.01
    assert straight.confidence < 0.01
    assert cross.confidence_along > 0.02
    # Across the road the position is fixed, whatever happens along it.
    assert abs(straight.shift_across_m - 1.5) < 0.3  # the GPS was 1.5 m east (right) of the true pose
    assert abs(cross.shift_m - math.hypot(1.5, 4.0)) < 0.3


@pytest.mark.parametrize("method", ["grid", "dense"])
def test_bad_input_gives_a_reason_not_an_exception(method, validator, dense, handmade, osm_dir):
    tile, labels, true = handmade["straight"]
    frame = validator.bev_frame(labels)
    far = _shifted(tile, true, 100.0, 0.0)  # 100 m east of the only street
    cases = {
        NO_ROAD_IN_RADIUS: (frame, tile, far),
        EMPTY_SEGMENTATION: (validator.bev_frame(np.full_like(labels, SIDEWALK)), tile, true),
        TILE_TOO_SMALL: (
            frame,
            open_map(osm_dir / "darmstadt-komponistenviertel.osm.pbf").tile(49.8828, 8.6763, 30.0),
            GeoPose(49.8828, 8.6763, 0.0),
        ),
    }
    for reason, (f, t, gps) in cases.items():
        scene = Scene(reason, labels, f, t, gps)
        result = _correct(method, validator, dense, scene, gps)
        assert not result.corrected
        assert result.reason == reason
        assert result.pose == gps
        assert math.isfinite(result.time_s)
        if reason == NO_ROAD_IN_RADIUS:
            assert result.dice_before == 0.0  # the segmentation's road, and no map road in view
        if reason == TILE_TOO_SMALL:
            assert math.isnan(result.dice_before)
    assert validator.grid.reach_m + RADIUS > 30.0


def test_dense_with_odd_grid_dimensions(handmade):
    """An odd number of BEV rows and columns (coarse blocks padded, coarse grid off-centre) corrects as well."""
    from mapval_ros.validation.bev import BevGrid

    odd = FrameValidator(CameraModel.from_json(EXAMPLE_CALIBRATION), SIZE, grid=BevGrid(5.0, 40.0, 18.1, 0.2))
    assert odd.grid.rows % 2 and odd.grid.cols % 2
    tile, labels, true = handmade["cross"]
    result = DenseSearch(odd, 10.0)(odd.bev_frame(labels), tile, _shifted(tile, true, -2.2, 3.1))
    assert result.corrected
    assert result.shift_m == pytest.approx(math.hypot(2.2, 3.1), abs=0.25)
    assert result.dice_after > 0.98
