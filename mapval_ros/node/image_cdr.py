"""A ``sensor_msgs/Image`` read from the bytes the middleware delivered, its pixels a view of them, not a copy.

The node takes the segmentation serialised (``raw=True``): rclpy's own take deserialises the 2 MiB of a
2048×1024 mono8 frame into a C message and then copies them into a Python ``array``, on the executor
thread, before the frame can be queued (docs/benchmarks.md, *Node*: where a frame's latency goes).
:func:`image_from_cdr` reads the fields from the CDR (little-endian XCDR1: a 4-byte encapsulation
header, then each field aligned to its size from the header's end) and gives the pixels as a memoryview
of the bytes: what :mod:`mapval_ros.runtime.reading` reads of an Image, as it reads rclpy's and rosbags'
messages. A payload of another encapsulation (big endian, XCDR2) is deserialised by rclpy instead; one
that holds no Image raises ValueError.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TypeAlias

from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

#: The encapsulation id of plain little-endian CDR (XCDR1), what rmw writes on this machine.
_CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
#: The encapsulation header's length; the fields' alignment counts from its end.
_BODY = 4


@dataclass(frozen=True)
class ReceivedImage:
    """The fields of a ``sensor_msgs/Image`` that the node reads, ``data`` a view of the received bytes."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: memoryview


class _Reader:
    """CDR fields one after another from a payload, each aligned to its size from the encapsulation's end."""

    def __init__(self, payload: memoryview) -> None:
        self.payload, self.at = payload, _BODY

    def _take(self, size: int, align: int) -> int:
        start = self.at + (-(self.at - _BODY) % align)
        if start + size > len(self.payload):
            raise ValueError(f"the payload ({len(self.payload)} bytes) ends inside a field at byte {start}")
        self.at = start + size
        return start

    def stamp(self) -> Time:
        sec, nanosec = _TIME.unpack_from(self.payload, self._take(8, 4))
        return Time(sec=sec, nanosec=nanosec)

    def uint32(self) -> int:
        return int(_U32.unpack_from(self.payload, self._take(4, 4))[0])

    def uint8(self) -> int:
        return int(self.payload[self._take(1, 1)])

    def octets(self) -> memoryview:
        """A ``sequence<uint8>``: its length, then its bytes (a view)."""
        count = self.uint32()
        start = self._take(count, 1)
        return self.payload[start : start + count]

    def string(self) -> str:
        """A CDR string: its length with the terminating NUL, its UTF-8 bytes, the NUL."""
        chunk = self.octets()
        if not chunk or chunk[-1] != 0:
            raise ValueError("a string field does not end in NUL")
        return bytes(chunk[:-1]).decode()


#: A segmentation as the node holds it: read from its bytes, or deserialised by rclpy.
SegmentationImage: TypeAlias = ReceivedImage | Image


def image_from_cdr(payload: bytes) -> SegmentationImage:
    """The Image serialised in ``payload``; ValueError (with the reason) when it holds none."""
    view = memoryview(payload).cast("B")
    if bytes(view[:2]) != _CDR_LE:
        if len(view) < _BODY:
            raise ValueError(f"a payload of {len(view)} bytes has no encapsulation header")
        try:
            return deserialize_message(payload, Image)
        except RuntimeError as exc:  # rclpy's RMWError: the middleware could not read it
            raise ValueError(f"not a serialised Image: {exc}") from exc
    read = _Reader(view)
    stamp = read.stamp()
    header = Header(stamp=stamp, frame_id=read.string())
    height, width = read.uint32(), read.uint32()
    encoding = read.string()
    is_bigendian = read.uint8()
    step = read.uint32()
    return ReceivedImage(header, height, width, encoding, is_bigendian, step, read.octets())
