"""PoseBuffer: nearest/interpolated pose within max_pose_age, reasons, resets on backward stamps."""
from __future__ import annotations

import math

import pytest

from mapval_ros.pose_buffer import PoseBuffer


def test_interpolates_position_and_heading_between_neighbours() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    buf.add_fix(10.0, 49.0, 8.0)
    buf.add_fix(10.1, 49.001, 8.002)
    buf.add_heading(10.0, 0.2)
    buf.add_heading(10.1, 0.4)
    m = buf.match(10.025)
    assert m.pose is not None and m.interpolated
    assert m.pose.lat == pytest.approx(49.00025)
    assert m.pose.lon == pytest.approx(8.0005)
    assert m.pose.yaw == pytest.approx(0.25)
    assert m.age_s == pytest.approx(0.025)


def test_heading_interpolates_the_short_way_across_pi() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    buf.add_fix(0.0, 49.0, 8.0)
    buf.add_heading(0.0, math.pi - 0.1)
    buf.add_heading(0.1, -math.pi + 0.1)
    m = buf.match(0.05)
    assert abs(abs(m.pose.yaw) - math.pi) < 1e-9


def test_nearest_when_only_one_side_is_close_enough() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    buf.add_fix(10.0, 49.0, 8.0)
    buf.add_fix(11.0, 50.0, 9.0)
    buf.add_heading(10.05, 1.0)
    m = buf.match(10.1)
    assert m.pose.lat == 49.0 and m.pose.lon == 8.0 and m.pose.yaw == 1.0
    assert not m.interpolated
    assert m.age_s == pytest.approx(0.1)


def test_a_later_sample_alone_is_used_when_close() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    buf.add_fix(5.1, 49.0, 8.0)
    buf.add_heading(5.1, 0.0)
    assert buf.match(5.0).pose is not None


def test_no_match_gives_the_reason() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    m = buf.match(1.0)
    assert m.pose is None and "GPS fix: none received" in m.reason and "heading: none received" in m.reason
    buf.add_fix(0.0, 49.0, 8.0)
    buf.add_heading(0.95, 0.0)
    m = buf.match(1.0)
    assert m.pose is None and m.missing == ("fix",)
    assert "GPS fix: nearest is 1.000 s from the frame (max_pose_age 0.2 s)" in m.reason
    assert "heading" not in m.reason
    assert m.age_s == pytest.approx(0.05)


def test_backward_stamps_reset_the_stream() -> None:
    buf = PoseBuffer(max_pose_age=0.2)
    for i in range(50):
        buf.add_fix(100.0 + 0.1 * i, 49.0 + i * 1e-5, 8.0)
        buf.add_heading(100.0 + 0.1 * i, 0.0)
    # the bag loops: stamps start again at 100 s, at another position
    buf.add_fix(100.0, 48.0, 7.0)
    buf.add_heading(100.0, 1.0)
    assert buf.resets == 2
    m = buf.match(100.05)
    assert (m.pose.lat, m.pose.lon, m.pose.yaw) == (48.0, 7.0, 1.0)
    # nothing of the earlier pass is left to match a frame of the new pass
    assert buf.match(104.0).pose is None


def test_capacity_bounds_memory_and_rejects_bad_age() -> None:
    buf = PoseBuffer(max_pose_age=0.2, capacity=10)
    for i in range(100):
        buf.add_fix(float(i), 49.0, 8.0)
        buf.add_heading(float(i), 0.0)
    assert buf.match(5.0).pose is None
    assert buf.match(95.0).pose is not None
    with pytest.raises(ValueError):
        PoseBuffer(max_pose_age=0.0)
    with pytest.raises(ValueError):
        buf.max_pose_age = math.nan


def test_wait_for_returns_when_the_late_samples_arrive() -> None:
    import threading
    import time

    buf = PoseBuffer(max_pose_age=0.2)
    buf.add_fix(9.0, 49.0, 8.0)
    buf.add_heading(9.0, 0.0)
    assert buf.match(10.0).pose is None
    start = time.monotonic()
    assert not buf.wait_for(10.0, 0.05)
    assert time.monotonic() - start >= 0.04

    def late() -> None:
        buf.add_fix(10.0, 49.0, 8.0)
        buf.add_heading(10.0, 0.5)

    timer = threading.Timer(0.05, late)
    timer.start()
    assert buf.wait_for(10.0, 5.0)
    timer.join()
    assert buf.match(10.0).pose.yaw == 0.5
