"""AlarmTracker: k-of-n raise, m-good clear, levels, messages, NaN is no evidence."""

from __future__ import annotations

import math

import pytest

from mapval_ros.runtime.alarms import AlarmTracker, Debounce, Level, MetricAlarm, default_alarms

GOOD = {"ios": 0.95, "iom": 0.95, "dice": 0.95}


def fp(ios: float) -> dict[str, float]:
    return {"ios": ios, "iom": 0.95, "dice": 0.95}


def test_one_noisy_frame_does_not_raise() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=3, window_n=5, clear_m=4))
    for metrics in (GOOD, fp(0.5), GOOD, GOOD, fp(0.5), GOOD, GOOD, GOOD):
        assert t.update(metrics).level == Level.OK


def test_raise_after_k_of_n_and_clear_after_m_good() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=3, window_n=5, clear_m=4))
    levels = [t.update(m).level for m in (fp(0.81), GOOD, fp(0.81))]
    assert levels == [Level.OK, Level.OK, Level.OK]
    report = t.update(fp(0.81))
    assert report.level == Level.WARN
    assert report.message == "false-positive road: IoS 0.81 < 0.85"
    assert [a.metric for a in report.raised_now] == ["ios"]
    # three good frames do not clear it, the fourth does; a bad frame restarts the count
    for _ in range(3):
        r = t.update(GOOD)
        assert r.level == Level.WARN and "clears after" in r.message
    assert t.update(fp(0.8)).level == Level.WARN
    for _ in range(3):
        assert t.update(GOOD).level == Level.WARN
    assert t.update(GOOD).level == Level.OK
    assert t.raised_count == 1


def test_error_level_and_messages_for_each_metric() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=2, window_n=3, clear_m=2))
    bad = {"ios": 0.5, "iom": 0.8, "dice": 0.9}
    t.update(bad)
    r = t.update(bad)
    assert r.level == Level.ERROR
    assert {(a.metric, a.level) for a in r.active} == {("ios", Level.ERROR), ("iom", Level.WARN)}
    assert "false-positive road: IoS 0.50 < 0.70" in r.message
    assert "false-negative road: IoM 0.80 < 0.85" in r.message
    # ERROR frames stop but WARN frames go on: the alarm steps down to WARN after clear_m frames
    warn = {"ios": 0.8, "iom": 0.95, "dice": 0.95}
    t.update(warn)
    assert t.update(warn).level == Level.WARN


def test_nan_is_no_evidence() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=2, window_n=2, clear_m=1))
    t.update(fp(0.5))
    assert t.update({"ios": math.nan, "iom": math.nan, "dice": math.nan}).level == Level.OK
    assert t.update(fp(0.5)).level == Level.ERROR
    assert t.update({"ios": math.nan}).level == Level.ERROR


def test_message_shows_enough_digits_near_the_threshold() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=1, window_n=1, clear_m=1))
    assert t.update(fp(0.849)).message == "false-positive road: IoS 0.849 < 0.850"


def test_configure_changes_thresholds_at_run_time() -> None:
    t = AlarmTracker(debounce=Debounce(raise_k=1, window_n=1, clear_m=1))
    assert t.update(fp(0.9)).level == Level.OK
    t.configure(alarms=default_alarms(ios=(0.95, 0.7)))
    assert t.update(fp(0.9)).level == Level.WARN


@pytest.mark.parametrize("kwargs", [dict(raise_k=0), dict(raise_k=6, window_n=5), dict(clear_m=0)])
def test_bad_debounce_rejected(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        Debounce(**kwargs)


def test_bad_thresholds_rejected() -> None:
    with pytest.raises(ValueError, match="above warn"):
        MetricAlarm("ios", "IoS", "false-positive road", warn=0.6, error=0.7)
    with pytest.raises(ValueError):
        MetricAlarm("ios", "IoS", "false-positive road", warn=1.5, error=0.7)
