"""The shared frame slots: workers write each frame's messages into shared memory, the parent writes them out.

Megabytes of pixels then never go through a pipe (pickling and two copies
per frame, a third of the workers' throughput); a worker returns where each
message lies in its slot and, for image-sized messages, their CRC-32, which it
computes beside decoding instead of the parent reading every image again.

Placement: a message whose memory lies at the same offset within a 4 KiB
block as its place in the file can go from the slot to the file uncopied
(``DirectFile.write_large``). The frames of one bag have the same messages of
the same sizes, so frame j's bytes lie (j − w) frame sizes after those of w,
the last frame written: :class:`Placement` predicts the offsets, the worker
starts each large message there. A wrong guess (after a skipped frame, or from
the first frame, which also carries the schemas) costs one copy, nothing else:
the writer checks the alignment itself.
"""

from __future__ import annotations

import ctypes
import signal
from dataclasses import dataclass

import cv2
from isal.isal_zlib import crc32

from ..memory import keep_freed_buffers
from . import png
from .direct_file import DirectFile
from .frames import FrameJob, encode_frame, part_bytes
from .writer import LARGE_MESSAGE_BYTES

_SHARED: memoryview | None = None  # the worker's view of the parent's frame slots
#: Room left per image for its message head and for the place a worker may skip to align it.
_IMAGE_SLACK = 256 + DirectFile.BLOCK_BYTES
#: Room for a frame's small messages (fixes, heading, twist, camera info).
_SMALL_MESSAGES_BYTES = 4096

#: A message placed in a slot: (key, start, length, CRC-32 of its bytes or None for a small message).
Placed = tuple[str, int, int, "int | None"]


def init_worker(shared: ctypes.Array[ctypes.c_ubyte]) -> None:
    """Workers leave Ctrl-C to the parent, which stops them and removes the partial bag.

    OpenCV runs single-threaded in a worker: the workers already use every
    core, and more threads per process would only compete for them. Its log is
    silenced: an undecodable PNG is a skipped frame with its reason in the
    summary, not also lines of decoder messages on stderr.
    """
    global _SHARED
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    keep_freed_buffers()
    _SHARED = memoryview(shared).cast("B")


def encode_frame_to_slot(
    job: FrameJob, offset: int, capacity: int, phases: dict[str, int]
) -> list[Placed] | list[tuple[str, bytes | bytearray]]:
    """:func:`encode_frame` into the shared slot at ``offset``: returns where each message lies.

    A message whose key is in ``phases`` starts at a buffer offset ≡
    ``phases[key]`` modulo the block size. A frame larger than its slot (the
    PNG headers under-promised) returns its messages' bytes instead.
    """
    if _SHARED is None:
        raise RuntimeError("encode_frame_to_slot runs in a converter worker, after init_worker")
    messages = encode_frame(job)
    sizes = [len(part) if isinstance(part, bytes) else part.nbytes for _, part in messages]
    if sum(sizes) + len(phases) * DirectFile.BLOCK_BYTES > capacity:
        return [(key, part_bytes(part)) for key, part in messages]
    placed: list[Placed] = []
    cursor = offset
    for (key, part), size in zip(messages, sizes, strict=True):
        if key in phases:
            cursor += (phases[key] - cursor) % DirectFile.BLOCK_BYTES
        where = _SHARED[cursor : cursor + size]
        if isinstance(part, bytes):
            where[:] = part
        else:
            part.write_into(where)
        placed.append((key, cursor, size, crc32(where) if size >= LARGE_MESSAGE_BYTES else None))
        cursor += size
    return placed


def frame_bytes(job: FrameJob) -> int:
    """An upper bound of a frame's serialised size from its PNG headers (0 when a header is unreadable)."""
    decoded = [(job.label_ids, 1)]
    if job.image is not None and job.images == "raw":
        decoded.append((job.image, 3))
    if job.prediction is not None:
        decoded.append((job.prediction, 1))
    total = _SMALL_MESSAGES_BYTES
    for path, channels in decoded:
        header = png.read_header(path)
        if header is None:
            return 0
        total += header.width * header.height * channels + _IMAGE_SLACK
    if job.image is not None and job.images == "png":
        try:
            total += job.image.stat().st_size + _IMAGE_SLACK
        except OSError:
            return 0
    return total


class Placement:
    """Where the next frames' large messages will start in the bag file, modulo a block (see the module doc)."""

    def __init__(self, base_address: int) -> None:
        self._base = base_address  # the parent's address of the slots' first byte
        self._last: tuple[int, int, dict[str, int]] | None = None  # frame index, its size, key → data offset

    def observe(self, index: int, size: int, offsets: dict[str, int]) -> None:
        """Frame ``index`` took ``size`` bytes of the file; its large messages' data start at ``offsets``."""
        self._last = (index, size, offsets)

    def phases(self, index: int) -> dict[str, int]:
        """key → the slot-buffer offset, modulo the block size, at which frame ``index``'s message should start."""
        if self._last is None:
            return {}
        written, size, offsets = self._last
        shift = (index - written) * size
        return {key: (offset + shift - self._base) % DirectFile.BLOCK_BYTES for key, offset in offsets.items()}


@dataclass(frozen=True)
class FrameSlots:
    """The parent's view of the shared frame slots: ``count`` slots of ``capacity`` bytes."""

    buffer: memoryview
    count: int
    capacity: int
    placement: Placement
