"""What the converter reads of a PNG without decoding it: its size and kind, and whether its container is whole.

``--images png`` stores the dataset's PNG files as they are, so nothing
decodes them; a bit flip or a truncated file is still caught here, by the
CRC every PNG chunk carries (CRC-32 of its type and data) and the IEND chunk
that ends every PNG, at a small fraction of the cost of decoding it.
"""

from __future__ import annotations

import struct
from pathlib import Path

from isal.isal_zlib import crc32

from ..dataset.images import PNG_SIGNATURE, PngHeader, png_header
from ..errors import DatasetError

#: IHDR colour type of an RGB image without alpha.
COLOR_RGB = 2
_CHUNK_HEAD = struct.Struct(">I4s")


def read_header(path: Path | None) -> PngHeader | None:
    """The IHDR fields, or None if the file is missing, unreadable or not a PNG (the caller says what that means)."""
    if path is None:
        return None
    try:
        return png_header(path)
    except DatasetError:
        return None


def check_container(data: bytes | bytearray | memoryview, path: Path) -> None:
    """Raise DatasetError on ``path`` unless ``data`` is a whole PNG: signature, chunks with good CRCs, IEND last."""
    view = memoryview(data).cast("B")
    if view[:8] != PNG_SIGNATURE:
        raise DatasetError(f"{path}: not a PNG file")
    position = 8
    while True:
        if position + 12 > len(view):
            raise DatasetError(f"{path}: truncated PNG (no IEND chunk)")
        length, kind = _CHUNK_HEAD.unpack_from(view, position)
        end = position + 8 + length
        if end + 4 > len(view):
            raise DatasetError(f"{path}: truncated PNG (chunk {kind!r} at byte {position} runs past the end)")
        (stored,) = struct.unpack_from(">I", view, end)
        if crc32(view[position + 4 : end]) != stored:
            raise DatasetError(f"{path}: damaged PNG (CRC mismatch in chunk {kind!r} at byte {position})")
        position = end + 4
        if kind == b"IEND":
            return
