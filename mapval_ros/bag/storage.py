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
  (tmpfs, some network file systems) the same buffer is written normally.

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
    ``close``. The last partial block is written padded and the file then
    truncated to its true length, so every write is block-aligned.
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
                self._write_out(self.BUFFER_BYTES)
                self._written += self.BUFFER_BYTES
                self._fill = 0
        return size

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
            self._write_out(padded)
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

    def _write_out(self, length: int) -> None:
        """Write the first ``length`` bytes of the buffer at the file position of the buffer."""
        done = 0
        while done < length:
            try:
                done += os.pwrite(self._fd, self._view[done:length], self._written + done)
            except OSError as exc:
                # Some file systems open with O_DIRECT and refuse the write: go on without it.
                if exc.errno != errno.EINVAL or not self.direct:
                    raise
                fcntl.fcntl(self._fd, fcntl.F_SETFL, fcntl.fcntl(self._fd, fcntl.F_GETFL) & ~os.O_DIRECT)
                self.direct = False


class StreamingMcapWriter(McapWriter):
    """rosbags' MCAP storage, with large uncompressed messages written as single-message chunks."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.bio.close()  # rosbags has written the magic and the header record through a normal file
        self.bio = DirectFile(self.path, self.path.read_bytes())

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        size = memoryview(data).nbytes
        if self.compression or size < LARGE_MESSAGE_BYTES:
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
        self.bio.write(data)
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
    """rosbags' rosbag2 ``Writer`` whose MCAP storage is :class:`StreamingMcapWriter`."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: StreamingMcapWriter}
