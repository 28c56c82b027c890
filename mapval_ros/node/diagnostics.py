"""``diagnostic_msgs`` from the ROS-free statuses of :mod:`mapval_ros.runtime.status`.

Levels are the message's own constants, which are ``bytes`` in rclpy: a plain
int would be rejected with ``ROS_PYTHON_CHECK_FIELDS=1`` and serialise garbage
without it, so :func:`to_level` is the one place a level becomes a message value.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ..runtime.alarms import Level
from ..runtime.status import StatusBuilder

_LEVELS = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
    Level.STALE: DiagnosticStatus.STALE,
}


def to_level(level: Level) -> bytes:
    """The ``DiagnosticStatus.level`` value (a one-byte ``bytes``) for an alarm level."""
    return _LEVELS[Level(level)]


def to_msg(status: StatusBuilder) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=to_level(status.level),
        name=status.name,
        message=status.message,
        hardware_id=status.hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in status.values],
    )


def make_array(stamp: Time, statuses: list[StatusBuilder]) -> DiagnosticArray:
    """A ``DiagnosticArray`` of the statuses with header stamp ``stamp`` (a builtin_interfaces Time)."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [to_msg(s) for s in statuses]
    return array


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a received status as a dict."""
    return {kv.key: kv.value for kv in status.values}
