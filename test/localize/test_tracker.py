"""The self-correction tracker: offsets learnt only in the directions a scene fixes, jumps gated out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _osm import CROSSROADS, local_roads
from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.localize import DenseSearch
from mapval_ros.localize.result import NO_ROAD_IN_RADIUS, LocalizationResult
from mapval_ros.localize.tracker import OffsetTracker
from mapval_ros.map import open_map
from mapval_ros.synth.raycast import render
from mapval_ros.synth.world import GroundRaster, Pose2D
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel
from mapval_ros.validation.validator import FrameValidator

FRAME = LocalFrame(49.87, 8.65)


def _pose(x: float, y: float, yaw: float) -> GeoPose:
    lat, lon = FRAME.to_geodetic(x, y)
    return GeoPose(float(lat), float(lon), yaw)


def _result(gps_xy, true_xy, road_yaw, along_conf, across_conf, turn_deg=0.0) -> LocalizationResult:
    """A correction that moved the fix at ``gps_xy`` to ``true_xy`` on a road of ``road_yaw``."""
    gps = _pose(*gps_xy, road_yaw)
    return LocalizationResult(
        True,
        "",
        "dense",
        gps,
        _pose(*true_xy, road_yaw + math.radians(turn_deg)),
        confidence=min(along_conf, across_conf),
        confidence_along=along_conf,
        confidence_across=across_conf,
        road_yaw=road_yaw,
        heading_change_deg=turn_deg,
    )


def _xy(pose: GeoPose) -> np.ndarray:
    return np.array([float(v) for v in FRAME.to_local(pose.lat, pose.lon)])


def test_straight_road_fixes_only_the_across_offset():
    bias = np.array([2.0, 1.5])  # the GPS reads 2 m east and 1.5 m north of the truth
    tracker = OffsetTracker()
    rng = np.random.default_rng(0)
    north = math.pi / 2
    for k in range(10):
        true = np.array([0.0, 10.0 * k])
        measured = true + np.array([rng.normal(0, 0.1), rng.normal(0, 3.0)])  # along: anywhere (ambiguous)
        assert tracker.update(_result(true + bias, measured, north, 0.0005, 0.15), stamp=0.1 * k, frame=FRAME)
    corrected = _xy(tracker.apply(_pose(*(np.array([0.0, 100.0]) + bias), north), FRAME))
    assert corrected[0] == pytest.approx(0.0, abs=0.15)  # across (east): learnt
    assert corrected[1] == pytest.approx(100.0 + bias[1], abs=0.01)  # along (north): untouched
    # Then a street east-west: now north is across and gets fixed, east stays.
    east = 0.0
    for k in range(10):
        true = np.array([10.0 * k, 100.0])
        measured = true + np.array([rng.normal(0, 3.0), rng.normal(0, 0.1)])
        tracker.update(_result(true + bias, measured, east, 0.0005, 0.15), stamp=1.0 + 0.1 * k, frame=FRAME)
    corrected = _xy(tracker.apply(_pose(*(np.array([100.0, 100.0]) + bias), east), FRAME))
    assert corrected == pytest.approx([100.0, 100.0], abs=0.2)
    assert tracker.accepted == 20 and tracker.rejected == 0


def test_rejects_ambiguous_uncorrected_and_jumps():
    tracker = OffsetTracker()
    north = math.pi / 2
    for k in range(5):
        tracker.update(_result((1.0, 10.0 * k), (0.0, 10.0 * k), north, 0.05, 0.15, turn_deg=-1.0), 0.1 * k, FRAME)
    assert tracker.offset == pytest.approx([-1.0, 0.0], abs=0.05)
    assert math.degrees(tracker.yaw_offset) == pytest.approx(-1.0, abs=0.1)
    before = tracker.offset.copy()
    # The next street, 12 m away, fits as well: a jump far beyond the tracked uncertainty.
    assert not tracker.update(_result((1.0, 50.0), (-11.0, 50.0), north, 0.05, 0.15), 0.6, FRAME)
    assert "gated out" in tracker.last_reason
    assert not tracker.update(_result((1.0, 60.0), (0.0, 60.0), north, 0.001, 0.002), 0.7, FRAME)
    assert "ambiguous" in tracker.last_reason
    gps = _pose(1.0, 70.0, north)
    assert not tracker.update(LocalizationResult.not_corrected("dense", gps, NO_ROAD_IN_RADIUS), 0.8, FRAME)
    assert NO_ROAD_IN_RADIUS in tracker.last_reason
    assert tracker.offset == pytest.approx(before)
    assert tracker.rejected == 3
    # The uncertainty grows while nothing is learnt.
    std_east = math.sqrt(tracker.covariance[0, 0])
    tracker.update(LocalizationResult.not_corrected("dense", gps, NO_ROAD_IN_RADIUS), 60.8, FRAME)
    assert math.sqrt(tracker.covariance[0, 0]) > std_east + 1.0


def test_dense_results_on_a_drive_converge(tmp_path):
    """Driving north towards a crossing with a constant GPS bias: across first, along once the crossing shows."""
    lat, lon = 49.87, 8.65
    tile = open_map(local_roads(tmp_path / "cross.osm", lat, lon, CROSSROADS, [[1, 2, 3], [4, 2, 5]], 8)).tile(
        lat, lon, 400.0
    )
    validator = FrameValidator(CameraModel.from_json(EXAMPLE_CALIBRATION), (1024, 512))
    search = DenseSearch(validator, 5.0)
    tracker = OffsetTracker()
    bias = np.array([1.2, -2.0])
    yaw = math.pi / 2
    along_used = []
    for k, y in enumerate((-90.0, -80.0, -70.0, -30.0, -25.0, -20.0)):
        raster = GroundRaster(tile, 2.0, y)
        labels = render(validator.camera, raster, [], Pose2D(2.0, y, yaw), np.random.default_rng(k)).labels
        gps = GeoPose(*(float(v) for v in tile.frame.to_geodetic(2.0 + bias[0], y + bias[1])), yaw)
        # As the node does: search around the tracked pose, measure the offset from the raw fix.
        result = search(validator.bev_frame(labels), tile, tracker.apply(gps, tile.frame))
        assert tracker.update(result, stamp=float(k), frame=tile.frame, fix=gps), tracker.last_reason
        along_used.append("along" in tracker.last_reason)
    est = tracker.apply(GeoPose(*(float(v) for v in tile.frame.to_geodetic(2.0 + bias[0], bias[1])), yaw), tile.frame)
    x, y = (float(v) for v in tile.frame.to_local(est.lat, est.lon))
    assert x == pytest.approx(2.0, abs=0.2)  # across: learnt on the straight part
    assert y == pytest.approx(0.0, abs=0.5)  # along: learnt once the crossing is in view
    assert along_used[:3] == [False, False, False] and any(along_used[3:])


def test_self_correction_follows_a_drive_and_resets_when_time_goes_back(tmp_path):
    from mapval_ros.localize.tracker import SelfCorrection

    lat, lon = 49.87, 8.65
    points = ((0.0, -300.0), (0.0, 300.0), (-300.0, 40.0), (300.0, 40.0))  # a street, and one crossing 40 m north
    tile = open_map(local_roads(tmp_path / "t.osm", lat, lon, points, [[1, 2], [3, 4]], 7)).tile(lat, lon, 400.0)
    validator = FrameValidator(CameraModel.from_json(EXAMPLE_CALIBRATION), (1024, 512))
    correction = SelfCorrection()
    bias = (2.5, -1.0)
    yaw = math.pi / 2
    for k, y in enumerate((-40.0, -30.0, -20.0, -10.0)):
        labels = render(
            validator.camera, GroundRaster(tile, 1.75, y), [], Pose2D(1.75, y, yaw), np.random.default_rng(k)
        ).labels
        fix = GeoPose(*(float(v) for v in tile.frame.to_geodetic(1.75 + bias[0], y + bias[1])), yaw + 0.03)
        pose, result = correction.correct(validator, labels, tile, fix, stamp=100.0 + k)
        assert result.corrected
    x, _ = (float(v) for v in tile.frame.to_local(pose.lat, pose.lon))
    assert x == pytest.approx(1.75, abs=0.2)
    assert pose.yaw == pytest.approx(yaw, abs=math.radians(0.3))
    assert correction.tracker.accepted == 4
    correction.correct(validator, labels, tile, fix, stamp=5.0)  # a bag played again from the start
    assert correction.tracker.accepted == 1
