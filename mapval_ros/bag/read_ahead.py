"""A bag's messages read, deserialised and their PNG segmentations decoded on a thread ahead of the validation.

Reading a chunk, decompressing it, deserialising a message and inflating a PNG all
release the GIL (file reads, zstd, NumPy copies, OpenCV), so on a second core they
overlap the validation of the frames before: a bag of PNG-compressed 2048×1024 masks,
whose decoding costs more than validating them, runs at the rate of the slower of the
two instead of their sum. At most ``depth`` messages wait, so memory stays bounded.
A PNG that does not decode is passed on as it is, and the validation reports it as the
node would.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from ..errors import MapvalError
from ..image_messages.rosimage import array_to_image
from ..runtime.reading import png_label_pixels

_END = object()


@dataclass(frozen=True)
class DecodedSegmentation:
    """A ``CompressedImage`` segmentation decoded: an ``Image``'s fields, with the message's header."""

    header: Any
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes


def _decoded(msg: Any) -> Any:
    if not hasattr(msg, "format"):
        return msg
    try:
        pixels, encoding = png_label_pixels(msg)
        fields = array_to_image(pixels, encoding)
    except MapvalError:
        return msg
    return DecodedSegmentation(msg.header, fields.height, fields.width, encoding, 0, fields.step, fields.data)


def read_ahead(
    messages: Iterator[tuple[str, int, Any]], segmentation: str, depth: int = 16
) -> Iterator[tuple[str, int, Any]]:
    """``messages`` as they come, produced on a thread; the ``segmentation`` topic's PNGs decoded there."""
    waiting: queue.Queue[Any] = queue.Queue(depth)
    stop = threading.Event()

    def produce() -> None:
        try:
            for topic, log_ns, msg in messages:
                item = (topic, log_ns, _decoded(msg) if topic == segmentation else msg)
                while not stop.is_set():
                    try:
                        waiting.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            waiting.put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, which raises it where it reads
            waiting.put(exc)

    thread = threading.Thread(target=produce, name="mapval-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item = waiting.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        while thread.is_alive():
            try:
                waiting.get(timeout=0.1)
            except queue.Empty:
                pass
        thread.join()
