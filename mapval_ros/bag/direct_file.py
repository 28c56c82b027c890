"""A write-only file written in whole blocks from one page-aligned buffer, with ``O_DIRECT`` where allowed.

Why: a bag is written once and read later, so the page cache it would fill is
wasted, and on a VM whose freed memory goes back to the host the first write
of fresh page-cache pages costs kernel CPU per megabyte (``bench/write_bench.py``).
With ``O_DIRECT`` the kernel writes from our buffer; where the file system
refuses it (tmpfs, some network file systems) the same buffer is written
normally. :meth:`DirectFile.write_large` writes the whole blocks of a large
message straight from the caller's memory when its address and the file
position agree modulo a block (the converter's workers place images so).
"""

from __future__ import annotations

import errno
import fcntl
import mmap
import os
from pathlib import Path

import numpy as np


class DirectFile:
    """A new file, written in whole blocks from one page-aligned buffer, with ``O_DIRECT`` if allowed.

    The file-like subset a writer needs (``write``, ``tell``, ``close``) and
    :meth:`write_large`. The last partial block is written padded and the file
    then truncated to its true length, so every write is block-aligned: the
    bytes before the buffer (``_written``) are always whole blocks.
    """

    #: Buffer size: a multiple of every logical block size in use (512 B, 4 KiB).
    BUFFER_BYTES = 4 << 20
    BLOCK_BYTES = 4096

    def __init__(self, path: Path) -> None:
        """Create ``path`` (it must not exist)."""
        self.direct = hasattr(os, "O_DIRECT")
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
        try:
            self._fd = os.open(path, flags | (os.O_DIRECT if self.direct else 0), 0o644)
        except OSError as exc:
            if exc.errno != errno.EINVAL:
                raise
            self.direct = False
            self._fd = os.open(path, flags, 0o644)
        self._buffer = mmap.mmap(-1, self.BUFFER_BYTES)
        self._view = memoryview(self._buffer)
        self._fill = 0
        self._written = 0  # bytes of the file before the buffer
        self.uncopied_bytes = 0  # written by write_large straight from the caller's memory

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        size = len(view)
        while view:
            take = min(len(view), self.BUFFER_BYTES - self._fill)
            self._view[self._fill : self._fill + take] = view[:take]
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
        self._pwrite([self._view[: self._fill], view[head : head + middle]], self._written)
        self._written += self._fill + middle
        self._fill = 0
        self.uncopied_bytes += middle
        self.write(view[head + middle :])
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
            self._view[self._fill : padded] = bytes(padded - self._fill)
            self._pwrite([self._view[:padded]], self._written)
            os.ftruncate(self._fd, size)
        finally:
            self.discard()

    def discard(self) -> None:
        """Close without writing the buffer (the file is being thrown away).

        The buffer is left to the garbage collector rather than closed: after an
        error in a write, the traceback still holds slices of it, and closing
        a buffer with live slices raises ``BufferError``.
        """
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
            del self._view, self._buffer

    def _flush(self) -> None:
        """Write the buffer, which holds whole blocks, and empty it."""
        self._pwrite([self._view[: self._fill]], self._written)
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


def address_of(view: memoryview) -> int:
    """The memory address of ``view``'s first byte (what ``O_DIRECT`` needs aligned)."""
    return np.frombuffer(view, np.uint8).ctypes.data
