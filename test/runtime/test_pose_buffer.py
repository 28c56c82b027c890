"""PoseBuffer: the pose of a frame's own stamp or none; interpolation and the impossible-motion rule worked by hand."""

from __future__ import annotations

import math
import threading
import time

import pytest

from _waiting import TIMEOUT_S, ShiftedClock, WatchedCondition
from mapval_ros.geo import ground_distance_m
from mapval_ros.runtime import pose_buffer
from mapval_ros.runtime.pose_buffer import POSITION_SLACK_M, YAW_SLACK_RAD, PoseBuffer, PoseRules

# Hand-worked numbers: at 49° N the meridian's radius of curvature is a (1 - e²) / (1 - e² sin² 49°)^1.5
# = 6 371 848 m (WGS84 a = 6 378 137 m, e² = 0.00669438), so 1e-4 degrees of latitude are 11.12 m.
# Two samples 0.1 s apart may differ by at most 70 m/s * 0.1 s + 3 m = 10 m, and turn by at most
# 2 rad/s * 0.1 s + 0.1 rad = 0.3 rad.
RULES = PoseRules(max_pose_age=0.2, max_nearest_age=0.02, max_speed_mps=70.0, max_yaw_rate=2.0)
FRAME = 1.0 / 30.0


def buffer_with(fixes: list[tuple[float, float, float]], headings: list[tuple[float, float]]) -> PoseBuffer:
    buf = PoseBuffer(RULES)
    for stamp, lat, lon in fixes:
        buf.add_fix(stamp, lat, lon)
    for stamp, yaw in headings:
        buf.add_heading(stamp, yaw)
    return buf


def test_the_numbers_used_by_hand() -> None:
    assert POSITION_SLACK_M == 3.0 and YAW_SLACK_RAD == 0.1
    assert ground_distance_m(49.0, 8.0, 49.0001, 8.0) == pytest.approx(11.121, abs=1e-3)
    # east: the prime vertical's radius a / (1 - e² sin² 49°)^0.5 = 6 390 332 m, times cos 49° = 0.656059
    assert ground_distance_m(49.0, 8.0, 49.0, 8.0001) == pytest.approx(7.317, abs=1e-3)


def test_interpolates_position_and_heading_between_neighbours() -> None:
    # 5e-5 degrees north (5.56 m) in 0.1 s is 55.6 m/s: one trajectory. At 10.04 s, 0.4 of the way.
    buf = buffer_with([(10.0, 49.0, 8.0), (10.1, 49.00005, 8.0)], [(10.0, 0.2), (10.1, 0.45)])
    m = buf.match(10.04)
    assert m.pose is not None and m.interpolated and m.waiting_for == ()
    assert m.pose.lat == pytest.approx(49.00002, abs=1e-12)
    assert m.pose.lon == pytest.approx(8.0, abs=1e-12)
    assert m.pose.yaw == pytest.approx(0.2 + 0.4 * 0.25)
    assert m.age_s == pytest.approx(0.04)


def test_heading_interpolates_the_short_way_across_pi() -> None:
    # pi - 0.1 to -pi + 0.1 is a turn of 0.2 rad through pi (below 0.3 rad in 0.1 s); halfway is pi.
    buf = buffer_with([(0.0, 49.0, 8.0), (0.1, 49.0, 8.0)], [(0.0, math.pi - 0.1), (0.1, -math.pi + 0.1)])
    m = buf.match(0.05)
    assert abs(abs(m.pose.yaw) - math.pi) < 1e-9


def test_a_sample_with_the_frame_stamp_is_its_pose_and_needs_no_wait() -> None:
    buf = buffer_with([(5.0, 49.0, 8.0), (5.0 + FRAME, 49.004, 8.0)], [(5.0, 1.0), (5.0 + FRAME, -2.0)])
    m = buf.match(5.0 + FRAME)
    assert (m.pose.lat, m.pose.lon, m.pose.yaw) == (49.004, 8.0, -2.0)
    assert m.age_s == 0.0 and not m.interpolated and m.waiting_for == ()


def test_impossible_speed_between_fixes_gives_no_pose_with_the_reason() -> None:
    # 1e-4 degrees (11.12 m) in 0.1 s: more than the 10 m allowed. 0.8e-4 degrees (8.90 m) is allowed.
    jump = buffer_with([(10.0, 49.0, 8.0), (10.1, 49.0001, 8.0)], [(10.0, 0.0), (10.1, 0.0)])
    m = jump.match(10.05)
    assert m.pose is None and m.missing == ("fix", "heading") and m.waiting_for == ()
    # nor is the heading interpolated across the jump of the fixes
    assert m.reason == (
        "GPS fix and heading: the fixes around the frame are not one trajectory: 11 m in 0.100 s "
        "(more than max_speed_mps 70 m/s)"
    )
    assert jump.jumps == 1
    # nor a single sample across the jump, however near the frame is to it
    assert jump.match(10.099).pose is None and jump.match(10.001).pose is None
    # the samples themselves still serve frames of their own stamps
    assert jump.match(10.0).pose.lat == 49.0 and jump.match(10.1).pose.lat == 49.0001
    fine = buffer_with([(10.0, 49.0, 8.0), (10.1, 49.00008, 8.0)], [(10.0, 0.0), (10.1, 0.0)])
    assert fine.match(10.05).pose.lat == pytest.approx(49.00004, abs=1e-12) and fine.jumps == 0


def test_impossible_turn_between_headings_gives_no_pose() -> None:
    # 0.35 rad in 0.1 s is more than the 0.3 rad allowed; 0.25 rad is allowed.
    jump = buffer_with([(10.0, 49.0, 8.0), (10.1, 49.0, 8.0)], [(10.0, 0.0), (10.1, 0.35)])
    m = jump.match(10.05)
    assert m.pose is None and m.missing == ("fix", "heading")
    assert m.reason == (
        "GPS fix and heading: the headings around the frame are not one trajectory: 20° in 0.100 s "
        "(more than max_yaw_rate 2 rad/s)"
    )
    fine = buffer_with([(10.0, 49.0, 8.0), (10.1, 49.0, 8.0)], [(10.0, 0.0), (10.1, 0.25)])
    assert fine.match(10.05).pose.yaw == pytest.approx(0.125)


def test_a_frame_never_takes_the_previous_frames_fix() -> None:
    """A replay at 30 Hz whose frames are 400 m apart: frame 1 comes before its own fix."""
    lat_step = 400.0 / 111_195.0
    buf = buffer_with([(100.0, 49.0, 8.0)], [(100.0, 0.5)])
    m = buf.match(100.0 + FRAME)
    # the previous fix is 0.033 s old: more than max_nearest_age, and no later sample yet
    assert m.pose is None and m.waiting_for == ("fix", "heading")
    assert m.reason == (
        "GPS fix and heading: nearest is 0.033 s before the frame (one sample serves within "
        "max_nearest_age 0.02 s, two around it within max_pose_age 0.2 s)"
    )
    # its own fix and heading arrive: the frame's pose, exactly
    buf.add_fix(100.0 + FRAME, 49.0 + lat_step, 8.0)
    buf.add_heading(100.0 + FRAME, -1.0)
    m = buf.match(100.0 + FRAME)
    assert (m.pose.lat, m.pose.yaw, m.age_s) == (49.0 + lat_step, -1.0, 0.0)
    # frame 2's fix never comes, frame 3's does: frame 2 lies between two places, and gets no pose
    buf.add_fix(100.0 + 3 * FRAME, 49.0 + 3 * lat_step, 8.0)
    buf.add_heading(100.0 + 2 * FRAME, 2.0)
    m = buf.match(100.0 + 2 * FRAME)
    assert m.pose is None and m.missing == ("fix",) and m.waiting_for == ()
    assert m.reason.startswith("GPS fix: the fixes around the frame are not one trajectory: 800 m in 0.067 s")
    # frame 4's heading never comes, frame 5's does: not interpolated across the fixes' jumps either
    buf.add_fix(100.0 + 4 * FRAME, 49.0 + 4 * lat_step, 8.0)
    buf.add_heading(100.0 + 3 * FRAME, 2.05)
    buf.add_heading(100.0 + 5 * FRAME, 2.1)  # a slow turn: the headings alone would be one trajectory
    buf.add_fix(100.0 + 5 * FRAME, 49.0 + 5 * lat_step, 8.0)
    m = buf.match(100.0 + 4 * FRAME)
    assert m.pose is None and m.missing == ("heading",)
    assert m.reason.startswith("heading: the fixes around the frame are not one trajectory: 400 m in 0.033 s")
    assert buf.jumps == 6  # each fix after the first, and the headings of frames 1 and 2


def test_a_single_sample_serves_within_max_nearest_age() -> None:
    buf = buffer_with([(10.0, 49.0, 8.0)], [(10.0, 1.0)])
    m = buf.match(10.015)
    assert m.pose is not None and m.age_s == pytest.approx(0.015) and not m.interpolated
    assert m.waiting_for == ("fix", "heading")  # a later sample could still improve it: the caller may wait
    assert buf.match(10.025).pose is None
    # a later sample alone, close enough (the frame before the first fix)
    early = buffer_with([(5.01, 49.0, 8.0)], [(5.01, 0.0)])
    assert early.match(5.0).pose is not None and early.match(5.0).waiting_for == ()


def test_beyond_max_pose_age_no_interpolation() -> None:
    buf = buffer_with([(10.0, 49.0, 8.0), (10.5, 49.0, 8.0)], [(10.0, 0.0), (10.5, 0.0)])
    m = buf.match(10.15)
    assert m.pose is None
    assert m.reason.startswith("GPS fix and heading: nearest is 0.150 s before the frame")
    assert "two around it within max_pose_age 0.2 s" in m.reason


def test_no_sample_gives_the_reason() -> None:
    buf = PoseBuffer(RULES)
    m = buf.match(1.0)
    assert m.pose is None and m.reason == "GPS fix and heading: none received"
    assert m.missing == ("fix", "heading") and m.waiting_for == ("fix", "heading")


def test_backward_stamps_reset_the_stream() -> None:
    buf = PoseBuffer(RULES)
    for i in range(50):
        buf.add_fix(100.0 + 0.1 * i, 49.0 + i * 1e-5, 8.0)
        buf.add_heading(100.0 + 0.1 * i, 0.0)
    # the bag loops: stamps start again at 100 s, at another position
    buf.add_fix(100.0, 48.0, 7.0)
    buf.add_heading(100.0, 1.0)
    assert buf.resets == 2 and buf.jumps == 0
    m = buf.match(100.01)
    assert (m.pose.lat, m.pose.lon, m.pose.yaw) == (48.0, 7.0, 1.0)
    # nothing of the earlier pass is left to match a frame of the new pass
    assert buf.match(104.0).pose is None


def test_capacity_bounds_memory() -> None:
    buf = PoseBuffer(RULES, capacity=10)
    for i in range(100):
        buf.add_fix(float(i), 49.0, 8.0)
        buf.add_heading(float(i), 0.0)
    assert buf.match(5.0).pose is None
    assert buf.match(95.0).pose is not None


@pytest.mark.parametrize(
    "changes", [{"max_pose_age": 0.0}, {"max_speed_mps": math.nan}, {"max_yaw_rate": -1.0}, {"max_nearest_age": 0.5}]
)
def test_rules_reject_bad_values(changes: dict) -> None:
    with pytest.raises(ValueError):
        PoseRules(**{**RULES.__dict__, **changes})


def test_wait_for_returns_when_the_late_samples_arrive() -> None:
    buf = buffer_with([(9.0, 49.0, 8.0)], [(9.0, 0.0)])
    assert buf.match(10.0).pose is None
    start = time.monotonic()
    assert buf.wait_for(10.0, 0.05, silent_s=TIMEOUT_S) >= 0.04  # nothing comes: the wait ends at its bound
    assert time.monotonic() - start >= 0.04 and buf.waits == 1

    buf._arrived = arrived = WatchedCondition(buf._lock)  # to add the samples only once the frame waits for them
    waited: list[float] = []
    frame = threading.Thread(target=lambda: waited.append(buf.wait_for(10.0, TIMEOUT_S, silent_s=TIMEOUT_S)))
    frame.start()
    assert arrived.waiting.wait(TIMEOUT_S)
    buf.add_fix(10.0, 49.0, 8.0)
    buf.add_heading(10.0, 0.5)
    frame.join(TIMEOUT_S)
    assert waited and 0.0 < waited[0] < TIMEOUT_S and buf.waits == 2  # woken by the samples, not the bound
    assert buf.match(10.0).pose.yaw == 0.5
    assert buf.wait_for(10.0, 5.0, silent_s=10.0) == 0.0 and buf.waits == 2  # nothing to wait for: not a wait


def test_a_silent_stream_is_not_waited_for(monkeypatch) -> None:
    clock = ShiftedClock(monkeypatch, pose_buffer)
    buf = buffer_with([(9.0, 49.0, 8.0)], [])
    clock.advance(1.0)  # a second on: headings never came
    buf.add_fix(10.0, 49.0, 8.0)  # fixes keep coming
    assert buf.wait_for(10.0, TIMEOUT_S, silent_s=0.5) == 0.0 and buf.waits == 0
