"""``sensor_msgs/CompressedImage`` as image_transport's ``compressed`` transport writes it, decoded without ROS.

compressed_image_transport publishes on ``<image topic>/compressed`` and sets
``format`` to ``"<raw encoding>; <codec> compressed <target>"``: for an rgb8
camera image compressed as PNG that is ``"rgb8; png compressed bgr8"``. The
bytes are a standard PNG or JPEG file; ``bgr8`` says that OpenCV decodes them
to BGR as it always does, and the subscriber converts to the raw encoding. A
Cityscapes ``leftImg8bit`` PNG is such a file as it is, so a converter can put
its bytes into a bag unchanged with :data:`PNG_RGB8_FORMAT`. Older publishers
write only the codec (``"jpeg"``); a target of ``rgb`` means the pixels went
into the file with red and blue swapped.
"""

from __future__ import annotations

import cv2
import numpy as np

from .rosimage import ImageEncodingError

#: ``format`` of an rgb8 image sent as a PNG file, as compressed_image_transport writes it.
PNG_RGB8_FORMAT = "rgb8; png compressed bgr8"
CODECS = ("png", "jpeg")


def codec_and_swap(fmt: str) -> tuple[str, bool]:
    """The codec of a ``format`` string and whether red and blue were swapped before compressing."""
    raw, sep, transport = fmt.partition(";")
    if not sep:  # an older publisher: the codec alone
        codec = raw.strip().lower()
        return ("jpeg" if codec == "jpg" else codec), False
    words = transport.split()
    if len(words) < 2 or words[1] != "compressed":
        return transport.strip(), False
    target = words[2] if len(words) > 2 else ""
    return words[0], target.startswith("rgb")


def compressed_to_rgb(fmt: str, data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray:
    """The pixels of a compressed image as RGB (H, W, 3) uint8; :class:`ImageEncodingError` with the reason if not."""
    codec, swapped = codec_and_swap(fmt)
    if codec not in CODECS:
        raise ImageEncodingError(
            f"unsupported CompressedImage format {fmt!r} (expected {' or '.join(CODECS)}, "
            f"as image_transport's compressed transport writes it)"
        )
    buffer = (
        np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
    )
    rgb = cv2.imdecode(buffer, cv2.IMREAD_COLOR_RGB) if buffer.size else None
    if rgb is None:
        raise ImageEncodingError(f"CompressedImage data ({buffer.size} bytes) is not a readable {codec} file")
    return np.ascontiguousarray(rgb[:, :, ::-1]) if swapped else rgb
