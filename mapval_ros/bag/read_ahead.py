"""A bag's messages read and deserialised on a thread ahead of the validation, their PNG segmentations decoded
on a pool of threads beside it.

Reading a chunk, decompressing it and deserialising a message release the GIL for
most of their time (file reads, zstd, NumPy copies), and OpenCV's PNG decoder for
all of it, so they overlap the validation of the frames before. Inflating a 2048×1024
label PNG costs more than validating it, so one decoder would bound the rate at its
own; :data:`DECODERS` of them decode consecutive frames at once, and on two cores the
rate is that of the CPU the whole frame costs, not of the decoder. The frames come
out in the bag's order whatever order their decodes finish in: each waits in the
queue as a future. At most ``depth`` messages wait (decoded or being decoded), so
memory stays bounded. A PNG that does not decode is passed on as it is, and the
validation reports it as the node would.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from typing import Any

from ..errors import MapvalError
from ..image_messages.rosimage import array_to_image
from ..runtime.reading import png_label_pixels

_END = object()
#: PNG decoders at once: one per core of the two the goal is set on (more only take turns on them).
DECODERS = 2


def _decoded(msg: Any) -> Any:
    """A ``CompressedImage`` segmentation as an ``Image``'s fields with its header; ``msg`` itself if not PNG."""
    try:
        pixels, encoding = png_label_pixels(msg)
        return replace(array_to_image(pixels, encoding), header=msg.header)
    except MapvalError:
        return msg


def read_ahead(
    messages: Iterator[tuple[str, int, Any]], segmentation: str, depth: int = 16, decoders: int = DECODERS
) -> Iterator[tuple[str, int, Any]]:
    """``messages`` as they come, produced on a thread; the ``segmentation`` topic's PNGs decoded on ``decoders``."""
    waiting: queue.Queue[Any] = queue.Queue(depth)
    stop = threading.Event()
    pool = ThreadPoolExecutor(decoders, thread_name_prefix="mapval-decode")

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                waiting.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for topic, log_ns, msg in messages:
                png = topic == segmentation and hasattr(msg, "format")
                if not put((topic, log_ns, pool.submit(_decoded, msg) if png else msg)):
                    return
            put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, which raises it where it reads
            put(exc)

    thread = threading.Thread(target=produce, name="mapval-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item = waiting.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            topic, log_ns, msg = item
            yield topic, log_ns, msg.result() if isinstance(msg, Future) else msg
    finally:
        stop.set()
        while thread.is_alive():
            try:
                waiting.get(timeout=0.1)
            except queue.Empty:
                pass
        thread.join()
        pool.shutdown(cancel_futures=True)
