"""The geodetic conventions against cases worked by hand."""

import math

import numpy as np
import pytest

from mapval_ros.geo import (
    LocalFrame,
    box_circle,
    compass_to_yaw,
    grow_box,
    quaternion_to_yaw,
    yaw_to_compass,
    yaw_to_quaternion,
)


def test_frame_centre_is_origin_and_axes_are_east_north():
    frame = LocalFrame(49.8728, 8.6512)  # Darmstadt
    x, y = frame.to_local(49.8728, 8.6512)
    assert abs(x) < 1e-6 and abs(y) < 1e-6
    # One arc-minute of latitude north is about 1853 m (WGS84 meridian arc at 50 deg N: 1853.2 m).
    x, y = frame.to_local(49.8728 + 1 / 60, 8.6512)
    assert abs(x) < 1e-3
    assert y == pytest.approx(1853.2, abs=1.0)
    # East along the parallel: 1 arc-minute of longitude = 1855.3 m * cos(lat) (approximately, on the ellipsoid).
    x, y = frame.to_local(49.8728, 8.6512 + 1 / 60)
    assert x == pytest.approx(1855.3 * math.cos(math.radians(49.8728)), rel=3e-3)
    assert abs(y) < 1.0


def test_frame_round_trip_vectorised():
    frame = LocalFrame(53.54, 9.98)
    rng = np.random.default_rng(0)
    lat = 53.54 + rng.uniform(-0.02, 0.02, 1000)
    lon = 9.98 + rng.uniform(-0.03, 0.03, 1000)
    x, y = frame.to_local(lat, lon)
    lat2, lon2 = frame.to_geodetic(x, y)
    assert np.max(np.abs(lat2 - lat)) < 1e-9 and np.max(np.abs(lon2 - lon)) < 1e-9
    # one point at a time: the same numbers, to the bit (the grid of map tiles relies on it)
    assert [frame.point_to_local(a, b) for a, b in zip(lat, lon, strict=True)] == list(zip(x, y, strict=True))


def test_frame_rejects_bad_centre():
    with pytest.raises(ValueError):
        LocalFrame(float("nan"), 8.0)
    with pytest.raises(ValueError):
        LocalFrame(89.9, 8.0)


@pytest.mark.parametrize(
    "heading, yaw",
    [
        (0.0, math.pi / 2),
        (90.0, 0.0),
        (180.0, -math.pi / 2),
        (270.0, math.pi),
        (45.0, math.pi / 4),
        (360.0, math.pi / 2),
    ],
)
def test_compass_to_enu_yaw(heading, yaw):
    assert compass_to_yaw(heading) == pytest.approx(yaw)
    assert yaw_to_compass(yaw) == pytest.approx(heading % 360.0)


def test_compass_vectorised():
    np.testing.assert_allclose(compass_to_yaw(np.array([0.0, 90.0])), [math.pi / 2, 0.0])


def test_quaternion_yaw_round_trip_and_errors():
    for yaw in (-3.0, -0.5, 0.0, 1.0, 3.1):
        assert quaternion_to_yaw(*yaw_to_quaternion(yaw)) == pytest.approx(yaw)
    # Unnormalised but valid: same yaw.
    x, y, z, w = yaw_to_quaternion(0.7)
    assert quaternion_to_yaw(2 * x, 2 * y, 2 * z, 2 * w) == pytest.approx(0.7)
    with pytest.raises(ValueError):
        quaternion_to_yaw(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        quaternion_to_yaw(float("nan"), 0.0, 0.0, 1.0)


def test_geopose_from_compass():
    from mapval_ros.geo import GeoPose

    pose = GeoPose.from_compass(50.0, 8.0, 90.0)  # driving east
    assert pose.yaw == pytest.approx(0.0)
    assert GeoPose.from_compass(50.0, 8.0, 10.0).heading_deg == pytest.approx(10.0)


def test_ground_distance_agrees_with_the_local_frame():
    from mapval_ros.geo import ground_distance_m

    rng = np.random.default_rng(4)
    for lat0, lon0 in zip(rng.uniform(-70, 70, 30), rng.uniform(-179, 179, 30), strict=True):
        frame = LocalFrame(lat0, lon0)
        for distance, angle in zip((5.0, 400.0, 3000.0), rng.uniform(0, 2 * math.pi, 3), strict=True):
            lat, lon = frame.to_geodetic(distance * math.cos(angle), distance * math.sin(angle))
            assert ground_distance_m(lat0, lon0, float(lat), float(lon)) == pytest.approx(distance, rel=1e-6)


@pytest.mark.parametrize("lat", [0.0, 49.87, -70.0])
def test_a_grown_box_holds_every_point_within_the_margin_and_little_more(lat):
    box = (8.60, lat - 0.01, 8.62, lat + 0.01)
    grown = grow_box(box, 250.0)
    corners = [(box[1], box[0]), (box[1], box[2]), (box[3], box[0]), (box[3], box[2])]
    for c_lat, c_lon in corners:
        frame = LocalFrame(c_lat, c_lon)
        angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        lats, lons = frame.to_geodetic(250.0 * np.cos(angles), 250.0 * np.sin(angles))
        assert np.all((grown[0] < lons) & (lons < grown[2]) & (grown[1] < lats) & (lats < grown[3]))
    north_m = (grown[3] - box[3]) * 111_000.0
    assert 250.0 < north_m < 250.0 * 1.03 + 2.0


def test_the_circle_of_a_box_passes_through_its_corners():
    lat0, lon0, radius = box_circle((8.0, 49.0, 8.02, 49.01))
    assert (lat0, lon0) == pytest.approx((49.005, 8.01))
    corner = LocalFrame(lat0, lon0).to_local(49.01, 8.02)
    assert radius == pytest.approx(math.hypot(*map(float, corner)), rel=0.01)
