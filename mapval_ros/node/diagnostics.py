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


class KeyValues:
    """A node's ``KeyValue`` messages, the last one of each key kept while the key's value stays the same.

    Most of a frame's values are the last frame's (the topics, the map file, counters that seldom move), and
    making a message costs ten times comparing its string. A kept message is never changed (a new value gets
    a new message), so an array already published, or one built at the same time on another thread, is not
    touched; one message per key the node writes.
    """

    def __init__(self) -> None:
        self._kept: dict[str, KeyValue] = {}

    def __call__(self, key: str, value: str) -> KeyValue:
        kept = self._kept.get(key)
        if kept is None or kept.value != value:
            kept = self._kept[key] = KeyValue(key=key, value=value)
        return kept


def to_msg(status: StatusBuilder, key_values: KeyValues) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=to_level(status.level),
        name=status.name,
        message=status.message,
        hardware_id=status.hardware_id,
        values=[key_values(k, v) for k, v in status.values],
    )


def make_array(stamp: Time, statuses: list[StatusBuilder], key_values: KeyValues) -> DiagnosticArray:
    """A ``DiagnosticArray`` of the statuses with header stamp ``stamp`` (a builtin_interfaces Time), its key/values
    from ``key_values``."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [to_msg(s, key_values) for s in statuses]
    return array


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a received status as a dict."""
    return {kv.key: kv.value for kv in status.values}
