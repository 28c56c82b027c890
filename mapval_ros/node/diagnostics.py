"""Building ``diagnostic_msgs`` statuses the way ``diagnostic_updater`` does (it is not a dependency).

The conventions kept from diagnostic_updater's ``DiagnosticStatusWrapper``:
the status name is ``"<node name>: <task>"``; ``hardware_id`` names the device the
status is about; values are ``KeyValue`` strings; ``summary`` sets level and
message, ``merge_summary`` raises the level and joins the messages with "; ".
Levels are the message's own constants, which are ``bytes`` in rclpy: a plain
int would be rejected with ``ROS_PYTHON_CHECK_FIELDS=1`` and serialise garbage
without it, so :func:`to_level` is the one place a level becomes a message value.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ..runtime.alarms import Level

_LEVELS = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
    Level.STALE: DiagnosticStatus.STALE,
}


def to_level(level: Level) -> bytes:
    """The ``DiagnosticStatus.level`` value (a one-byte ``bytes``) for an alarm level."""
    return _LEVELS[Level(level)]


def format_value(value: object) -> str:
    """A value as diagnostic_updater writes it: floats to 6 significant digits, NaN as ``nan``."""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class StatusBuilder:
    """A mutable status (diagnostic_updater's DiagnosticStatusWrapper): summary, merge, key/values."""

    def __init__(self, name: str, hardware_id: str = "") -> None:
        self.name = name
        self.hardware_id = hardware_id
        self.level = Level.OK
        self.message = ""
        self.values: list[tuple[str, str]] = []

    def summary(self, level: Level, message: str) -> None:
        self.level = Level(level)
        self.message = message

    def merge_summary(self, level: Level, message: str) -> None:
        """Raise the level to ``level`` if higher and append the message (diagnostic_updater's mergeSummary)."""
        level = Level(level)
        if level > self.level:
            self.level = level
        if message:
            self.message = f"{self.message}; {message}" if self.message else message

    def add(self, key: str, value: object) -> None:
        self.values.append((key, format_value(value)))

    def to_msg(self) -> DiagnosticStatus:
        return DiagnosticStatus(
            level=to_level(self.level),
            name=self.name,
            message=self.message,
            hardware_id=self.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in self.values],
        )


def make_array(stamp, statuses: list[StatusBuilder]) -> DiagnosticArray:
    """A ``DiagnosticArray`` of the statuses with header stamp ``stamp`` (a builtin_interfaces Time)."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [s.to_msg() for s in statuses]
    return array


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a received status as a dict."""
    return {kv.key: kv.value for kv in status.values}
