"""``sensor_msgs/Image`` buffers to numpy arrays and back, without ROS (cv_bridge is not available).

The encodings are those of ROS's ``sensor_msgs/image_encodings.hpp``; the buffer
layout follows the message definition: ``height`` rows of ``step`` bytes each
(``step`` ≥ ``width`` × bytes per pixel, padding at the end of a row allowed),
``data`` exactly ``step × height`` bytes, ``is_bigendian`` for multi-byte
channels. A message that breaks these rules raises :class:`ImageEncodingError`
with what was wrong, so a node can report it and go on. Used by the converter
(rosbags messages) and the node (rclpy messages) alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import MapvalError


class ImageEncodingError(MapvalError):
    """An image message whose encoding, size, step or data length is inconsistent or unsupported."""


@dataclass(frozen=True)
class Encoding:
    channels: int
    dtype: np.dtype

    @property
    def pixel_bytes(self) -> int:
        """Bytes of one pixel; a row without padding is ``width`` times this (its ``step``)."""
        return self.channels * self.dtype.itemsize


ENCODINGS: dict[str, Encoding] = {
    "mono8": Encoding(1, np.dtype(np.uint8)),
    "8UC1": Encoding(1, np.dtype(np.uint8)),
    "mono16": Encoding(1, np.dtype(np.uint16)),
    "16UC1": Encoding(1, np.dtype(np.uint16)),
    "rgb8": Encoding(3, np.dtype(np.uint8)),
    "bgr8": Encoding(3, np.dtype(np.uint8)),
    "8UC3": Encoding(3, np.dtype(np.uint8)),
    "rgba8": Encoding(4, np.dtype(np.uint8)),
    "bgra8": Encoding(4, np.dtype(np.uint8)),
}


@dataclass(frozen=True)
class ImageFields:
    """The fields of a ``sensor_msgs/Image``; the header only where a message's is carried over (a decoded
    ``CompressedImage``'s)."""

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes
    header: Any = None


def image_to_array(
    height: int,
    width: int,
    encoding: str,
    is_bigendian: int,
    step: int,
    data: bytes | bytearray | memoryview | np.ndarray,
) -> np.ndarray:
    """The pixels of an image message as an (H, W) or (H, W, C) array, a view of ``data`` where possible."""
    spec = ENCODINGS.get(encoding)
    if spec is None:
        raise ImageEncodingError(f"unsupported image encoding {encoding!r} (supported: {', '.join(ENCODINGS)})")
    if height <= 0 or width <= 0:
        raise ImageEncodingError(f"empty image: {width}x{height}")
    row_bytes = width * spec.pixel_bytes
    if step < row_bytes:
        raise ImageEncodingError(
            f"step {step} is smaller than width {width} x {spec.pixel_bytes} bytes per pixel = {row_bytes}"
        )
    if step % spec.dtype.itemsize:
        raise ImageEncodingError(f"step {step} is not a multiple of the {spec.dtype.itemsize}-byte channel size")
    buffer = (
        np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
    )
    if buffer.size != step * height:
        raise ImageEncodingError(
            f"data is {buffer.size} bytes, expected step {step} x height {height} = {step * height}"
        )
    rows = buffer.reshape(height, step)[:, :row_bytes]
    dtype = spec.dtype.newbyteorder(">" if is_bigendian else "<") if spec.dtype.itemsize > 1 else spec.dtype
    pixels = rows.view(dtype) if rows.flags.c_contiguous else np.ascontiguousarray(rows).view(dtype)
    shape = (height, width) if spec.channels == 1 else (height, width, spec.channels)
    return pixels.reshape(shape)


def array_to_image(array: np.ndarray, encoding: str) -> ImageFields:
    """An array as image message fields (little-endian, no row padding): the inverse of reading an Image,
    kept beside it; ``validate --bag`` decodes a PNG segmentation to these fields once, on its read-ahead thread
    (:mod:`mapval_ros.bag.read_ahead`), so the frame is then read as a raw Image is."""
    spec = ENCODINGS.get(encoding)
    if spec is None:
        raise ImageEncodingError(f"unsupported image encoding {encoding!r}")
    channels = 1 if array.ndim == 2 else array.shape[2]
    if array.ndim not in (2, 3) or channels != spec.channels or array.dtype != spec.dtype:
        raise ImageEncodingError(f"array {array.shape} {array.dtype} does not fit encoding {encoding!r}")
    height, width = array.shape[:2]
    contiguous = np.ascontiguousarray(array, dtype=spec.dtype.newbyteorder("<"))
    return ImageFields(height, width, encoding, 0, width * spec.pixel_bytes, contiguous.tobytes())


def to_rgb(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """An 8-bit colour image as RGB (H, W, 3), whatever its channel order."""
    if encoding in ("rgb8", "8UC3"):
        return pixels
    if encoding == "bgr8":
        return pixels[:, :, ::-1]
    if encoding == "rgba8":
        return pixels[:, :, :3]
    if encoding == "bgra8":
        return pixels[:, :, 2::-1]
    raise ImageEncodingError(f"encoding {encoding!r} is not an 8-bit colour encoding")
