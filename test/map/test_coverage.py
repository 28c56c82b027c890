"""A frame is not judged where the map has no road centreline within R of the vehicle: cases worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from _scenes import LAT, LON, make_tile, pose_at
from mapval_ros.map.coverage import COVERAGE_RADIUS_M, no_road_near
from mapval_ros.map.tile import MapTile, RoadSegments
from mapval_ros.runtime.settings import defaults


def tile_with(segments: list[tuple[tuple[float, float], tuple[float, float]]], radius: float = 300.0) -> MapTile:
    """A tile whose only roads are these centreline segments (local metres, the pose at the origin)."""
    tile = make_tile([], radius)
    n = len(segments)
    tile.segments = RoadSegments(
        np.array([s for s, _ in segments], dtype=float).reshape(n, 2),
        np.array([e for _, e in segments], dtype=float).reshape(n, 2),
        np.full(n, 6.0),
        np.zeros(n, dtype=np.int64),
    )
    return tile


AT_14 = ((-10.0, 14.0), (10.0, 14.0))  # an east-west road 14 m north of the vehicle
AT_16 = ((16.0, -10.0), (16.0, 10.0))  # a north-south road 16 m east
AT_15_END = ((9.0, 12.0), (30.0, 40.0))  # its nearest point is its start, at hypot(9, 12) = 15 m


@pytest.mark.parametrize(
    ("segments", "judged"),
    [([AT_14, AT_16], True), ([AT_14], True), ([AT_16], False), ([AT_15_END], True), ([], False)],
)
def test_a_road_within_15_m_makes_the_frame_judged(segments, judged):
    tile = tile_with(segments)
    assert COVERAGE_RADIUS_M == 15.0
    reason = no_road_near(tile, LAT, LON, COVERAGE_RADIUS_M)
    assert (reason == "") == judged
    if not judged:
        assert reason.startswith("not judged: the map has no road within 15 m of the vehicle")


def test_the_core_default_is_the_node_parameters_default():
    """Study and ``mapval validate`` default to :data:`COVERAGE_RADIUS_M` and say it is the node's: the node's comes
    from the shipped config/validator.yaml, so the two must agree."""
    assert defaults()["coverage_radius_m"] == COVERAGE_RADIUS_M


def test_the_radius_decides():
    pose = pose_at(make_tile([]), 0.0, 0.0, 0.0)
    tile = tile_with([AT_16])
    assert no_road_near(tile, pose.lat, pose.lon, 16.0) == ""
    assert no_road_near(tile, pose.lat, pose.lon, 15.9) != ""


def test_a_tile_that_does_not_reach_the_radius_is_refused():
    """Roads beyond the tile's edge are not in it: its answer there would depend on where it was cut."""
    with pytest.raises(ValueError, match="does not cover 15 m"):
        no_road_near(tile_with([AT_14], radius=10.0), LAT, LON, 15.0)
