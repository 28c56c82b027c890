"""``diagnostic_msgs/DiagnosticArray`` from the ROS-free statuses of :mod:`mapval_ros.runtime.status`, serialised here.

The node publishes an array of two statuses and some sixty key/values with every frame. Made as
rclpy message objects, that was a Python object per key/value, and rclpy's conversion of them
all to C on ``publish`` (a publish of the message took 160 µs, of its bytes 6 µs).
:class:`ArrayWriter` writes the message's bytes as the middleware would (little-endian CDR: a
4-byte encapsulation header, ``uint32`` lengths aligned to 4 from its end, strings with their
terminating NUL), and the node publishes them with ``Publisher.publish(bytes)``: subscribers
receive the same message (a test reads it back against rclpy's own serialisation).

Levels are the message's own constants (``bytes`` in rclpy), so :data:`_LEVELS` is the one
place a level becomes a message value.
"""

from __future__ import annotations

import struct

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus

from ..runtime.alarms import Level
from ..runtime.status import StatusBuilder

_LEVELS = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
    Level.STALE: DiagnosticStatus.STALE,
}
#: CDR, little endian, no options (what rmw writes before a ROS 2 message).
_ENCAPSULATION = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_PADDING = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")


#: Encoded strings an :class:`ArrayWriter` keeps at most (then it starts again): some hundred keys and values repeat.
MAX_KEPT = 4096


class ArrayWriter:
    """Serialises ``DiagnosticArray`` messages of statuses; keeps each string's encoded form for the next.

    A frame's keys, and most of its values (topics, the map file, counters that seldom move), are the last
    frame's, so a string is encoded once and then looked up. A string is cut at a NUL inside it, as rclpy's
    conversion (a C string) cuts it. One writer serves the threads that publish (a lookup racing a reset
    only encodes a string again).
    """

    def __init__(self) -> None:
        self._encoded: dict[str, bytes] = {}

    def array(self, stamp: Time, statuses: list[StatusBuilder]) -> bytes:
        """The serialised ``DiagnosticArray`` (header stamp ``stamp``, no frame_id) of the statuses."""
        parts = [_ENCAPSULATION, _TIME.pack(stamp.sec, stamp.nanosec)]
        at = self._put_strings(parts, 8, [""])  # header.frame_id
        at = _put_count(parts, at, len(statuses))
        for status in statuses:
            parts.append(_LEVELS[Level(status.level)])  # one byte
            at = self._put_strings(parts, at + 1, [status.name, status.message, status.hardware_id])
            at = _put_count(parts, at, len(status.values))
            at = self._put_strings(parts, at, [text for pair in status.values for text in pair])
        return b"".join(parts)

    def _put_strings(self, parts: list[bytes], at: int, texts: list[str]) -> int:
        """Append CDR strings (a ``uint32`` length with the NUL, aligned to 4; the UTF-8 bytes; a NUL) to a payload
        ``at`` bytes long; its new length."""
        encoded = self._encoded
        for text in texts:
            chunk = encoded.get(text)
            if chunk is None:
                data = text.encode()
                data = data[: data.index(b"\x00")] if b"\x00" in data else data
                chunk = _U32.pack(len(data) + 1) + data + b"\x00"
                if len(encoded) >= MAX_KEPT:
                    encoded.clear()
                encoded[text] = chunk
            pad = -at & 3
            if pad:
                parts.append(_PADDING[pad])
            parts.append(chunk)
            at += pad + len(chunk)
        return at


def _put_count(parts: list[bytes], at: int, count: int) -> int:
    """Append a sequence's ``uint32`` length, aligned to 4, to a payload ``at`` bytes long; its new length."""
    pad = -at & 3
    parts.append(_PADDING[pad] + _U32.pack(count))
    return at + pad + 4


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a received status as a dict."""
    return {kv.key: kv.value for kv in status.values}
