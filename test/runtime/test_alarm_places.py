"""Alarm messages say where most of the error is: the road of the frame that set the value."""

from __future__ import annotations

import math

from mapval_ros.runtime.alarms import AlarmTracker, Debounce, Level

ON_WILHELMINEN = "on Wilhelminenstraße (way 4312, 21 m²)"


def test_a_raised_alarm_names_the_road_of_the_last_frame_with_a_value() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=1, window_n=1, clear_m=1))
    report = t.update(
        {"ios": 0.95, "iom": 0.74, "dice": 0.9},
        {"iom": ON_WILHELMINEN, "ios": "off the map (3.0 m²)", "dice": ON_WILHELMINEN},
    )
    assert report.level == Level.WARN
    assert report.message == f"false-negative road: IoM 0.74 < 0.85, mostly {ON_WILHELMINEN}"
    # An undefined IoM is no evidence: the alarm, its value and its place stay those of the frame before.
    again = t.update({"ios": 0.95, "iom": math.nan, "dice": 0.9}, {"iom": "on Kasinostraße (way 77, 5.0 m²)"})
    assert again.message == report.message
    # The next frame below the threshold says its own road; a frame without a place says none.
    moved = t.update(
        {"ios": 0.6, "iom": 0.5, "dice": 0.6}, {"ios": "off the map (34 m²)", "iom": "on Kasinostraße (way 77, 5.0 m²)"}
    )
    assert moved.message == (
        "false-positive road: IoS 0.60 < 0.70, mostly off the map (34 m²); "
        "false-negative road: IoM 0.50 < 0.70, mostly on Kasinostraße (way 77, 5.0 m²); "
        "road disagreement: dice 0.60 < 0.70"
    )
    assert t.update({"ios": 0.6, "iom": 0.5, "dice": 0.6}).message == (
        "false-positive road: IoS 0.60 < 0.70; false-negative road: IoM 0.50 < 0.70; "
        "road disagreement: dice 0.60 < 0.70"
    )


def test_a_recovering_alarm_says_when_it_clears_not_where() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=1, window_n=1, clear_m=2))
    t.update({"ios": 0.95, "iom": 0.74, "dice": 0.9}, {"iom": ON_WILHELMINEN})
    report = t.update({"ios": 0.95, "iom": 0.9, "dice": 0.95}, {"iom": ON_WILHELMINEN})
    assert report.message == "false-negative road: IoM 0.90 >= 0.85, clears after 1 more good frame"
