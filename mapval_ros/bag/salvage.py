"""An MCAP file cut short (a crash while recording): its summary rebuilt from the records that were written.

A recorder that dies leaves no summary, no footer and perhaps half a chunk at the
end; everything before that is whole (each chunk has its own CRC). The records
are walked from the start by their length fields alone, reading only the heads of
chunks (their time span) and the schema and channel records (small), so a file of
gigabytes of images is scanned in milliseconds; the chunks themselves are then read
as :class:`~mapval_ros.bag.reader.BagReader` reads those of a whole file, in log-time
order, each checked against its CRC. What could not be read is counted in bytes.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.opcode import Opcode
from mcap.records import ChunkIndex

from .metadata import BagReadError
from .reader import MAGIC, RECORD_HEAD, McapFile, parse_summary

_CHUNK_TIMES = struct.Struct("<QQ")  # message start time, message end time
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, summary CRC
#: Records a rosbag2 file holds before and between its chunks that the rebuilt summary needs.
_KEPT = (Opcode.SCHEMA, Opcode.CHANNEL)


@dataclass(frozen=True)
class Salvaged:
    """A rebuilt file summary, and how many bytes at the file's end could not be read (0 for a whole data section)."""

    file: McapFile
    lost_bytes: int
    chunks: int


def rebuild_summary(path: Path) -> Salvaged:
    """The schemas, channels and chunk indexes of ``path`` from its records; BagReadError if it is no MCAP file."""
    try:
        with path.open("rb") as handle:
            size = handle.seek(0, io.SEEK_END)
            handle.seek(0)
            if handle.read(len(MAGIC)) != MAGIC:
                raise BagReadError(f"{path}: not an MCAP file (no MCAP magic at its start)")
            kept = bytearray()
            chunks: list[ChunkIndex] = []
            position, whole = len(MAGIC), False
            while position + RECORD_HEAD.size <= size:
                handle.seek(position)
                opcode, length = RECORD_HEAD.unpack(handle.read(RECORD_HEAD.size))
                if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    whole = True
                    break
                end = position + RECORD_HEAD.size + length
                if end > size:  # the record being written when the recorder stopped
                    break
                if opcode in _KEPT:
                    handle.seek(position)
                    kept += handle.read(end - position)
                elif opcode == Opcode.CHUNK:
                    start_time, end_time = _CHUNK_TIMES.unpack(handle.read(_CHUNK_TIMES.size))
                    chunks.append(_index(position, end - position, start_time, end_time))
                position = end
    except OSError as exc:
        raise BagReadError(f"cannot read {path}: {exc.strerror or exc}") from None
    return Salvaged(_summary(path, bytes(kept), chunks), 0 if whole else size - position, len(chunks))


def _index(offset: int, length: int, start_time: int, end_time: int) -> ChunkIndex:
    """A chunk index without message indexes: the reader then reads the chunk for any topic."""
    return ChunkIndex(
        message_start_time=start_time,
        message_end_time=end_time,
        chunk_start_offset=offset,
        chunk_length=length,
        message_index_offsets={},
        message_index_length=0,
        compression="",
        compressed_size=0,
        uncompressed_size=0,
    )


def _summary(path: Path, records: bytes, chunks: list[ChunkIndex]) -> McapFile:
    """The schemas and channels parsed as a summary's (with its checks), and the chunk indexes found."""
    footer = _FOOTER.pack(Opcode.FOOTER, _FOOTER.size - RECORD_HEAD.size, 0, 0, 0) + MAGIC  # ends the records
    try:
        parsed = parse_summary(path, records + footer, summary_start=0)
    except BagReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - whatever the mcap parser raises on a schema or channel that is damaged
        raise BagReadError(f"{path}: a schema or channel record is damaged ({type(exc).__name__})") from None
    start = min((index.message_start_time for index in chunks), default=None)
    return McapFile(path, parsed.channels, chunks, None, start)
