"""Label PNGs and camera images read from disk: label values checked, damaged files one-line errors.

A corrupted file must not become plausible numbers: a label PNG that is not a
PNG (a renamed JPEG is lossy, its edges are colours no label has) or that holds a
value no label of its encoding has is a :class:`~mapval_ros.errors.DatasetError`.
"""

from __future__ import annotations

import os
import struct
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from ..errors import DatasetError
from ..validation.labels import LABEL_ENCODINGS, decode_labels_counted, invalid_label_pixels

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_JPEG_SIGNATURE = b"\xff\xd8\xff"


def read_label_png(path: str | Path, encoding: str = "labelIds") -> np.ndarray:
    """A label PNG in ``encoding`` (``labelIds``, ``trainIds`` or ``color``) as labelIds (H×W uint8).

    OpenCV reads colour PNGs in BGR order; the channels are swapped back here, so
    ``color`` means the Cityscapes palette in RGB as it is stored in the file.
    A file that is not a PNG (a JPEG renamed: lossy, so its edges are colours no
    label has) or holds any value that is no label of ``encoding`` is a DatasetError.
    """
    path = Path(path)
    if encoding not in LABEL_ENCODINGS:
        raise DatasetError(f"label encoding must be labelIds, trainIds or color, not {encoding!r}")
    data = _read_bytes(path)
    _require_png(path, data[:8].tobytes())
    image = _decode(path, data, cv2.IMREAD_COLOR if encoding == "color" else cv2.IMREAD_UNCHANGED)
    if encoding != "color" and image.ndim == 3:
        raise DatasetError(
            f"{path}: a {encoding} label PNG must have one channel (8-bit grey), it has "
            f"{image.shape[2]} (an RGB or palette PNG; for colour-coded labels use the color encoding)"
        )
    if image.dtype != np.uint8:
        raise DatasetError(f"{path}: a {encoding} label PNG must be 8-bit, it is {image.dtype}")
    decoded_as = "color_bgr" if encoding == "color" else encoding
    labels, count = decode_labels_counted(image, decoded_as)
    if count:
        _, example = invalid_label_pixels(image, decoded_as)  # the value to name, on the error path only
        shown = f"#{example:06x}" if encoding == "color" else str(example)
        raise DatasetError(
            f"{path}: {count} pixels ({100.0 * count / (image.shape[0] * image.shape[1]):.2g} %) "
            f"hold no {encoding} label (e.g. {shown}): corrupt, or another encoding"
        )
    return labels


def _require_png(path: Path, head: bytes) -> None:
    if head[:8] == PNG_SIGNATURE:
        return
    kind = "a JPEG file" if head[:3] == _JPEG_SIGNATURE else "not a PNG file"
    raise DatasetError(f"{path}: {kind} (labels must be a lossless PNG)")


class PngHeader(NamedTuple):
    """A PNG's IHDR fields that say what it holds."""

    width: int
    height: int
    bit_depth: int
    color_type: int


def png_header(path: str | Path) -> PngHeader:
    """The IHDR fields from a PNG's first 26 bytes, without decoding it; DatasetError when it is not a PNG."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(26)
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None
    _require_png(path, head)
    if len(head) < 26 or head[12:16] != b"IHDR":
        raise DatasetError(f"{path}: a PNG without its header (truncated?)")
    header = PngHeader(*struct.unpack(">IIBB", head[16:26]))
    if header.width == 0 or header.height == 0:
        raise DatasetError(f"{path}: a PNG of {header.width}×{header.height} pixels")
    return header


def png_size(path: str | Path) -> tuple[int, int]:
    """Width and height from a PNG's header; DatasetError when it is not a PNG."""
    header = png_header(path)
    return header.width, header.height


def read_image(path: str | Path) -> np.ndarray:
    """A camera image (``leftImg8bit``) as H×W×3 RGB uint8 (decoded in that order: no channel swap)."""
    path = Path(path)
    return _decode(path, _read_bytes(path), cv2.IMREAD_COLOR_RGB)


def _read_bytes(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"missing file {path}")
    try:
        return np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None


def _decode(path: Path, data: np.ndarray, flag: int) -> np.ndarray:
    """Decode with OpenCV; what libpng or libjpeg print about a damaged file goes into the error, not on stderr.

    The codecs write to the process's stderr (file descriptor 2) directly, so it
    is pointed at a temporary file for the call: one thread decodes at a time.
    """
    with tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        try:
            image = cv2.imdecode(data, flag) if data.size else None
        except cv2.error as exc:  # e.g. a header promising more pixels than OpenCV decodes
            image = None
            captured.write(" ".join(str(exc).split()).encode())
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if image is not None:
            return image
        captured.seek(0)
        said = " ".join(captured.read(400).decode(errors="replace").split())
    raise DatasetError(f"cannot decode image {path}" + (f" ({said})" if said else ""))
