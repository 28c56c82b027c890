"""Validation alarms: thresholds on IoS, IoM and dice, debounced (no ROS).

One noisy frame must not flap an alarm, and one good frame must not clear it.
Each metric and each level (WARN, ERROR) has its own debouncer: it is raised
when at least ``raise_k`` of the last ``window_n`` frames are at or beyond the
level, and cleared after ``clear_m`` consecutive frames below it. A frame whose
metric is undefined (NaN: nothing to compare) is no evidence either way and
leaves the debouncers as they are.

Levels are ordered like ``diagnostic_msgs/DiagnosticStatus`` (OK < WARN < ERROR);
the ROS layer maps them to the message constants.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum


class Level(IntEnum):
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class MetricAlarm:
    """What a low value of one metric means, and its thresholds (a value below a threshold is bad)."""

    metric: str
    label: str
    meaning: str
    warn: float
    error: float

    def __post_init__(self) -> None:
        for name in ("warn", "error"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"{self.metric} {name} threshold must be in [0, 1], got {value}")
        if self.error > self.warn:
            raise ValueError(f"{self.metric}: error threshold {self.error} is above warn threshold {self.warn}")

    def level_of(self, value: float) -> Level:
        if value < self.error:
            return Level.ERROR
        if value < self.warn:
            return Level.WARN
        return Level.OK

    def threshold(self, level: Level) -> float:
        return self.error if level == Level.ERROR else self.warn


def default_alarms(
    ios: tuple[float, float] = (0.85, 0.7),
    iom: tuple[float, float] = (0.85, 0.7),
    dice: tuple[float, float] = (0.85, 0.7),
) -> tuple[MetricAlarm, ...]:
    """The three alarms with (warn, error) thresholds."""
    return (
        MetricAlarm("ios", "IoS", "false-positive road", *ios),
        MetricAlarm("iom", "IoM", "false-negative road", *iom),
        MetricAlarm("dice", "dice", "road disagreement", *dice),
    )


@dataclass(frozen=True)
class Debounce:
    """Raise after ``raise_k`` of the last ``window_n`` frames are bad; clear after ``clear_m`` good ones."""

    raise_k: int = 3
    window_n: int = 5
    clear_m: int = 5

    def __post_init__(self) -> None:
        if not (1 <= self.raise_k <= self.window_n):
            raise ValueError(f"need 1 <= raise_k <= window_n, got raise_k {self.raise_k}, window_n {self.window_n}")
        if self.clear_m < 1:
            raise ValueError(f"clear_m must be at least 1, got {self.clear_m}")


@dataclass
class _Debouncer:
    raised: bool = False
    good_run: int = 0
    window: deque[bool] = field(default_factory=deque)

    def update(self, bad: bool, rule: Debounce) -> bool:
        """Feed one frame; True when this frame raised the alarm."""
        self.window.append(bad)
        while len(self.window) > rule.window_n:
            self.window.popleft()
        if self.raised:
            self.good_run = 0 if bad else self.good_run + 1
            if self.good_run >= rule.clear_m:
                self.raised = False
                self.window.clear()
                self.good_run = 0
            return False
        if sum(self.window) >= rule.raise_k:
            self.raised = True
            self.good_run = 0
            return True
        return False


@dataclass(frozen=True)
class ActiveAlarm:
    metric: str
    level: Level
    message: str


@dataclass(frozen=True)
class AlarmReport:
    """The alarm state after one frame: the worst level, one message per raised alarm, what was newly raised."""

    level: Level
    active: tuple[ActiveAlarm, ...]
    raised_now: tuple[ActiveAlarm, ...]

    @property
    def message(self) -> str:
        return "; ".join(a.message for a in self.active)


def _pair(value: float, threshold: float) -> tuple[str, str]:
    """Two decimals, or as many as it takes to tell the value from the threshold (0.849 < 0.85)."""
    for digits in (2, 3, 4, 6):
        shown, limit = f"{value:.{digits}f}", f"{threshold:.{digits}f}"
        if shown != limit:
            break
    return shown, limit


class AlarmTracker:
    """Debounced alarms for the metrics of a stream of frames."""

    def __init__(self, alarms: tuple[MetricAlarm, ...] | None = None, debounce: Debounce | None = None) -> None:
        self.alarms = alarms if alarms is not None else default_alarms()
        self.debounce = debounce if debounce is not None else Debounce()
        self._state = {(a.metric, lvl): _Debouncer() for a in self.alarms for lvl in (Level.WARN, Level.ERROR)}
        self._last: dict[str, float] = {}
        self._places: dict[str, str] = {}
        self.raised_count = 0

    def configure(self, alarms: tuple[MetricAlarm, ...] | None = None, debounce: Debounce | None = None) -> None:
        """New thresholds or debouncing at run time; the raised state is kept, windows are trimmed on the next frame."""
        if alarms is not None:
            if {a.metric for a in alarms} != {a.metric for a in self.alarms}:
                raise ValueError("alarms must cover the same metrics")
            self.alarms = alarms
        if debounce is not None:
            self.debounce = debounce

    def reset(self) -> None:
        for state in self._state.values():
            state.raised = False
            state.good_run = 0
            state.window.clear()
        self._last.clear()
        self._places.clear()

    def update(self, metrics: dict[str, float], places: dict[str, str] | None = None) -> AlarmReport:
        """Feed the metrics of one frame (NaN = undefined) and get the alarm state. ``places`` says per metric
        where in the frame most of its error is ("on Wilhelminenstraße (way 4312, 21 m²)"); a message
        below its threshold ends with it ("..., mostly on Wilhelminenstraße (way 4312, 21 m²)")."""
        raised_now = []
        for alarm in self.alarms:
            value = float(metrics.get(alarm.metric, math.nan))
            if math.isnan(value):
                continue
            self._last[alarm.metric] = value
            self._places[alarm.metric] = (places or {}).get(alarm.metric, "")
            frame_level = alarm.level_of(value)
            for level in (Level.WARN, Level.ERROR):
                if self._state[(alarm.metric, level)].update(frame_level >= level, self.debounce):
                    raised_now.append((alarm, level))
        report = self.report()
        new = tuple(a for a in report.active if any(a.metric == m.metric and a.level == lvl for m, lvl in raised_now))
        self.raised_count += len(new)
        return AlarmReport(report.level, report.active, new)

    def raised(self) -> frozenset[tuple[str, Level]]:
        """The (metric, level) of every alarm raised now (a metric at ERROR has its WARN alarm raised too)."""
        return frozenset(key for key, state in self._state.items() if state.raised)

    def report(self) -> AlarmReport:
        """The current state without feeding a frame."""
        active = []
        for alarm in self.alarms:
            level = Level.OK
            for candidate in (Level.WARN, Level.ERROR):
                if self._state[(alarm.metric, candidate)].raised:
                    level = candidate
            if level != Level.OK:
                active.append(ActiveAlarm(alarm.metric, level, self._message(alarm, level)))
        worst = max((a.level for a in active), default=Level.OK)
        return AlarmReport(worst, tuple(active), ())

    def _message(self, alarm: MetricAlarm, level: Level) -> str:
        value = self._last.get(alarm.metric, math.nan)
        threshold = alarm.threshold(level)
        shown, limit = _pair(value, threshold)
        if value < threshold:
            place = self._places.get(alarm.metric)
            return f"{alarm.meaning}: {alarm.label} {shown} < {limit}" + (f", mostly {place}" if place else "")
        state = self._state[(alarm.metric, level)]
        remaining = self.debounce.clear_m - state.good_run
        return (
            f"{alarm.meaning}: {alarm.label} {shown} >= {limit}, "
            f"clears after {remaining} more good frame{'s' if remaining != 1 else ''}"
        )
