"""rosbags' ``Writer`` with an MCAP storage that moves image-sized messages to disk with one copy.

rosbags' own MCAP storage copies every message four times in memory (into a
record, into the chunk, out of the chunk, into the chunk record) and then
writes through the page cache. For a Cityscapes frame (about 10 MB of pixels)
that cost more than the whole rest of the conversion: on a VM whose freed
memory goes back to the host, the kernel's page-cache copy alone was
~3 ms per MB (bench/convert_bench.py). So, for a bag that rosbags' readers,
``mcap`` and ``ros2 bag`` read exactly as before:

- a message of at least :data:`LARGE_MESSAGE_BYTES` (the size at which rosbags
  closes a chunk anyway) is written as a chunk of its own, straight from the
  caller's buffer, with the same chunk index and message index records that
  rosbags writes for its chunks; smaller messages and compressed bags go
  through rosbags unchanged;
- the file is written by :class:`DirectFile`: through one reused, page-aligned
  buffer with ``O_DIRECT``, so no page cache is allocated for a bag that is
  written once and read later; where the file system refuses ``O_DIRECT``
  (tmpfs, some network file systems) the same buffer is written normally;
- a large message whose memory lies at the same offset within a block as its
  place in the file does (the converter's workers place them so) goes to the
  file from the caller's memory, not copied into that buffer first:
  ``DirectFile.write_large``.

Everything else (schemas, channels, summary, footer, ``metadata.yaml``) is
rosbags' code. The subclass uses rosbags' storage internals (its pending
chunk, chunk index list and record helpers), so setup.py pins rosbags to the
minor version it was tested with (0.11).
"""
from __future__ import annotations

import errno
import fcntl
import mmap
import os
from io import BytesIO
from pathlib import Path

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter, write_string, write_uint16, write_uint32, write_uint64

#: rosbags closes a chunk once it holds more than 1 MiB; a message this large gets a chunk of its own here.
LARGE_MESSAGE_BYTES = 1 << 20
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
#: Bytes of a Message record before its data: opcode, length, channel id, sequence, log and publish time.
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8


class DirectFile:
    """A write-only file written in whole blocks from one page-aligned buffer, with ``O_DIRECT`` if allowed.

    The file-like subset rosbags' MCAP storage uses: ``write``, ``tell``,
    ``close``; and :meth:`write_large`. The last partial block is written
    padded and the file then truncated to its true length, so every write is
    block-aligned: the bytes before the buffer (``_written``) are always whole
    blocks.
    """

    #: Buffer size: a multiple of every logical block size in use (512 B, 4 KiB).
    BUFFER_BYTES = 4 << 20
    BLOCK_BYTES = 4096

    def __init__(self, path: Path, head: bytes = b"") -> None:
        self.direct = hasattr(os, "O_DIRECT")
        flags = os.O_WRONLY | getattr(os, "O_CLOEXEC", 0)
        try:
            self._fd = os.open(path, flags | (os.O_DIRECT if self.direct else 0))
        except OSError as exc:
            if exc.errno != errno.EINVAL:
                raise
            self.direct = False
            self._fd = os.open(path, flags)
        self._buffer = mmap.mmap(-1, self.BUFFER_BYTES)
        self._view = memoryview(self._buffer)
        self._fill = 0
        self._written = 0  # bytes of the file before the buffer
        self.uncopied_bytes = 0  # written by write_large straight from the caller's memory
        self.write(head)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        size = len(view)
        while view:
            take = min(len(view), self.BUFFER_BYTES - self._fill)
            self._view[self._fill:self._fill + take] = view[:take]
            self._fill += take
            view = view[take:]
            if self._fill == self.BUFFER_BYTES:
                self._flush()
        return size

    def write_large(self, data: bytes | bytearray | memoryview) -> int:
        """:meth:`write`, but the whole blocks of ``data`` go to the file from ``data``'s own memory.

        Possible when ``data``'s address and the file position are at the same
        offset within a block (``O_DIRECT`` needs both block-aligned): then the
        bytes up to the file's next block boundary fill the buffer, the buffer
        and the whole blocks of ``data`` that follow are written in one call, and
        the rest starts the buffer anew. Otherwise ``data`` is copied as by :meth:`write`.
        """
        view = memoryview(data).cast("B")
        head = -self.tell() % self.BLOCK_BYTES  # bytes to the file's next block boundary
        if len(view) < head + self.BLOCK_BYTES or (address_of(view) + head) % self.BLOCK_BYTES:
            return self.write(view)
        self.write(view[:head])
        middle = (len(view) - head) // self.BLOCK_BYTES * self.BLOCK_BYTES
        self._pwrite([self._view[:self._fill], view[head:head + middle]], self._written)
        self._written += self._fill + middle
        self._fill = 0
        self.uncopied_bytes += middle
        self.write(view[head + middle:])
        return len(view)

    def tell(self) -> int:
        return self._written + self._fill

    def close(self) -> None:
        """Write the buffered tail (padded to a block), cut the file to its length, close it."""
        if self._fd < 0:
            return
        try:
            size = self.tell()
            padded = -(-self._fill // self.BLOCK_BYTES) * self.BLOCK_BYTES
            self._view[self._fill:padded] = bytes(padded - self._fill)
            self._pwrite([self._view[:padded]], self._written)
            os.ftruncate(self._fd, size)
        finally:
            self.discard()

    def discard(self) -> None:
        """Close without writing the buffer (the file is being thrown away)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
            self._view.release()
            self._buffer.close()

    def _flush(self) -> None:
        """Write the buffer, which holds whole blocks, and empty it."""
        self._pwrite([self._view[:self._fill]], self._written)
        self._written += self._fill
        self._fill = 0

    def _pwrite(self, views: list[memoryview], offset: int) -> None:
        """Write ``views`` one after the other from ``offset`` (whole blocks, block-aligned), all of them."""
        views = [view for view in views if len(view)]
        while views:
            try:
                done = os.pwritev(self._fd, views, offset)
            except OSError as exc:
                # Some file systems open with O_DIRECT and refuse the write: go on without it.
                if exc.errno != errno.EINVAL or not self.direct:
                    raise
                fcntl.fcntl(self._fd, fcntl.F_SETFL, fcntl.fcntl(self._fd, fcntl.F_GETFL) & ~os.O_DIRECT)
                self.direct = False
                continue
            offset += done
            while views and done >= len(views[0]):
                done -= len(views.pop(0))
            if views:
                views[0] = views[0][done:]


class StreamingMcapWriter(McapWriter):
    """rosbags' MCAP storage, with large uncompressed messages written as single-message chunks."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.bio.close()  # rosbags has written the magic and the header record through a normal file
        self.bio = DirectFile(self.path, self.path.read_bytes())
        #: File offset of the last message's data if it was written as a chunk of its own, else None.
        self.last_large_offset: int | None = None

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        size = memoryview(data).nbytes
        if self.compression or size < LARGE_MESSAGE_BYTES:
            self.last_large_offset = None
            super().write(connection, timestamp, data)
            return
        if self.chunk.bio.tell():
            if not self.chunk.msgs:  # schemas and channels only: give the chunk this message's time
                self.chunk.message_start_time = self.chunk.message_end_time = timestamp
            self.close_chunk()
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        self._write_message_chunk(connection.id, timestamp, data, size)

    def _write_message_chunk(self, channel: int, timestamp: int, data: bytes | memoryview, size: int) -> None:
        """One Chunk record holding one Message record, its Message Index, and its Chunk Index entry."""
        records = _MESSAGE_HEAD + size
        head = BytesIO()
        head.write(_OP_CHUNK.to_bytes(1, "little"))
        write_uint64(head, 8 + 8 + 8 + 4 + 4 + 8 + records)
        write_uint64(head, timestamp)
        write_uint64(head, timestamp)
        write_uint64(head, records)  # uncompressed size
        write_uint32(head, 0)  # no CRC, as rosbags
        write_string(head, "")  # no compression
        write_uint64(head, records)
        head.write(_OP_MESSAGE.to_bytes(1, "little"))
        write_uint64(head, records - 9)
        write_uint16(head, channel)
        write_uint32(head, 0)  # sequence
        write_uint64(head, timestamp)  # log time
        write_uint64(head, timestamp)  # publish time
        chunk_start = self.bio.tell()
        self.bio.write(head.getbuffer())
        self.last_large_offset = self.bio.tell()
        self.bio.write_large(data)
        chunk_end = self.bio.tell()

        index = BytesIO()
        index.write(_OP_MESSAGE_INDEX.to_bytes(1, "little"))
        write_uint64(index, 2 + 4 + 16)
        write_uint16(index, channel)
        write_uint32(index, 16)
        write_uint64(index, timestamp)
        write_uint64(index, 0)  # the message's offset in the chunk's records
        self.bio.write(index.getbuffer())

        entry = BytesIO()
        write_uint64(entry, timestamp)
        write_uint64(entry, timestamp)
        write_uint64(entry, chunk_start)
        write_uint64(entry, chunk_end - chunk_start)
        write_uint32(entry, 10)
        write_uint16(entry, channel)
        write_uint64(entry, chunk_end)
        write_uint64(entry, self.bio.tell() - chunk_end)
        write_string(entry, "")
        write_uint64(entry, records)  # compressed size
        write_uint64(entry, records)  # uncompressed size
        self.chunks.append(entry)

    def abort(self) -> None:
        self.bio.discard()


class BagWriter(Writer):
    """rosbags' rosbag2 ``Writer`` whose MCAP storage is :class:`StreamingMcapWriter`.

    The two queries are for a caller that places large messages in memory so
    that they are written uncopied (:meth:`DirectFile.write_large`).
    """

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: StreamingMcapWriter}

    def file_position(self) -> int:
        """Bytes in the ``.mcap`` file so far (rosbags' pending chunk of small messages not counted)."""
        return self.storage.bio.tell()

    def last_large_offset(self) -> int | None:
        """File offset of the data of the message just written, if it went uncompressed in a chunk of its own."""
        return self.storage.last_large_offset


def address_of(view: memoryview) -> int:
    """The memory address of ``view``'s first byte (what ``O_DIRECT`` needs aligned)."""
    return np.frombuffer(view, np.uint8).ctypes.data
