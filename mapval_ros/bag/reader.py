"""Reading a rosbag2 bag of MCAP files for replay, trusting nothing in it.

Every length, offset and count in a file may be wrong, so each record is read
into memory within the file's own bounds before the mcap library parses it
(a flipped length then cannot make it allocate gigabytes), and any error a
parser raises on such bytes is turned into a one-line :class:`BagReadError`
or, for a chunk, into a damaged chunk.

The summary (footer, schemas, channels, statistics, chunk indexes) is read at
opening and checked against its CRC; a file without one (truncated, or never
finished) is an error. Chunks are read when played, each checked against its
CRC: a damaged chunk is skipped and counted, not played and not fatal, because
the other chunks are whole (each has its own CRC) and a lost chunk is, for a
subscriber, what a lost message on the network is; publishing a bit flip
would not be. Messages come in log-time order across chunks (a heap over the
chunks that overlap in time), in file order among equal times.

``metadata.yaml`` says which files to read (``metadata``); what it says of
the topics is compared with the files, which are what gets played, and every
disagreement is reported in one warning.
"""

from __future__ import annotations

import heapq
import io
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame
import zstandard
from isal.isal_zlib import crc32
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Footer, Schema, Statistics
from mcap.stream_reader import StreamReader

from ..errors import first_of
from .metadata import BagMetadata, BagReadError, RecordedQos, parse_qos, read_metadata

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEAD = struct.Struct("<BQ")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, summary CRC
_CHUNK_FIELDS = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed CRC
_MESSAGE_FIELDS = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
#: How many disagreements between metadata.yaml and the files the warning names before it counts the rest.
_SHOWN = 4


@dataclass(frozen=True)
class Connection:
    """A topic as it is played: its name, its message type and the QoS it was recorded with."""

    topic: str
    msgtype: str
    qos: RecordedQos


@dataclass
class McapFile:
    """One ``.mcap`` file's summary: its channels (id → connection) and chunk indexes."""

    path: Path
    channels: dict[int, Connection]
    chunks: list[ChunkIndex]
    counts: dict[int, int] | None  # messages per channel id, from the statistics record
    start: int | None


@dataclass
class DamageReport:
    chunks: int = 0
    first_reason: str = ""
    topics: set[str] = field(default_factory=set)


class BagReader:
    """A bag opened for playing: its connections and start time, its messages, what was found wrong."""

    def __init__(self, bag: Path, files: list[McapFile] | None = None) -> None:
        """The bag ``bag`` as its ``metadata.yaml`` lists it, or, given ``files`` (read by :func:`read_summary` or
        :func:`~mapval_ros.bag.salvage.rebuild_summary`), those files as they are."""
        self.bag = bag
        metadata = read_metadata(bag) if files is None else None
        self.files = [read_summary(path) for path in metadata.files] if metadata is not None else files or []
        self.connections: list[Connection] = []
        for mcap in self.files:
            for connection in mcap.channels.values():
                if connection not in self.connections:
                    self.connections.append(connection)
        self.message_counts = self._counts()
        starts = [mcap.start for mcap in self.files if mcap.start is not None]
        self.start_time = min(starts) if starts else 0
        self.disagreements = _disagreements(metadata, self.connections, self.message_counts) if metadata else ""
        self.damage = DamageReport()

    def _counts(self) -> dict[Connection, int] | None:
        counts: dict[Connection, int] = dict.fromkeys(self.connections, 0)
        for mcap in self.files:
            if mcap.counts is None:
                return None
            for channel, count in mcap.counts.items():
                if channel in mcap.channels:
                    counts[mcap.channels[channel]] += count
        return counts

    def messages(self, connections: list[Connection], start_ns: int) -> Iterator[tuple[Connection, int, memoryview]]:
        """The messages of ``connections`` from bag time ``start_ns`` on, in log-time order, file after file."""
        wanted = set(connections)
        for mcap in self.files:
            try:
                handle = mcap.path.open("rb")
            except OSError as exc:
                raise BagReadError(f"cannot read {mcap.path}: {exc.strerror or exc}") from None
            with handle:
                channels = {cid for cid, connection in mcap.channels.items() if connection in wanted}
                yield from self._file_messages(handle, mcap, channels, start_ns)

    def _file_messages(
        self, handle: BinaryIO, mcap: McapFile, channels: set[int], start_ns: int
    ) -> Iterator[tuple[Connection, int, memoryview]]:
        chunks = sorted(
            (
                index
                for index in mcap.chunks
                if index.message_end_time >= start_ns
                and (not index.message_index_offsets or channels & set(index.message_index_offsets))
            ),
            key=lambda index: (index.message_start_time, index.chunk_start_offset),
        )
        queue: list[tuple[int, int, int, int, memoryview]] = []  # log time, chunk order, position, channel, data
        loaded = 0
        while loaded < len(chunks) or queue:
            # Load every chunk that may hold a message earlier than the earliest one queued.
            while loaded < len(chunks) and (not queue or chunks[loaded].message_start_time <= queue[0][0]):
                index = chunks[loaded]
                try:
                    found = _read_chunk(handle, mcap, index)
                except BagReadError as exc:
                    self._damaged(mcap, index, str(exc))
                    found = []
                for position, (log_time, channel, data) in enumerate(found):
                    if channel in channels and log_time >= start_ns:
                        heapq.heappush(queue, (log_time, loaded, position, channel, data))
                loaded += 1
            if queue:
                log_time, _, _, channel, data = heapq.heappop(queue)
                yield mcap.channels[channel], log_time, data

    def _damaged(self, mcap: McapFile, index: ChunkIndex, reason: str) -> None:
        if not self.damage.chunks:
            self.damage.first_reason = reason
        self.damage.chunks += 1
        self.damage.topics.update(mcap.channels[c].topic for c in index.message_index_offsets if c in mcap.channels)


def read_summary(path: Path) -> McapFile:
    """Footer, summary CRC and summary records of one file; BagReadError naming what is wrong."""
    try:
        with path.open("rb") as handle:
            size = handle.seek(0, io.SEEK_END)
            if size < 2 * len(MAGIC) + _FOOTER.size:
                raise BagReadError(f"{path}: not an MCAP file ({size} bytes)")
            handle.seek(0)
            head = handle.read(len(MAGIC))
            handle.seek(size - len(MAGIC) - _FOOTER.size)
            tail = handle.read(_FOOTER.size + len(MAGIC))
            if head != MAGIC:
                raise BagReadError(f"{path}: not an MCAP file (no MCAP magic at its start)")
            opcode, length, summary_start, _, summary_crc = _FOOTER.unpack_from(tail)
            if tail[-len(MAGIC) :] != MAGIC or opcode != Opcode.FOOTER or length != _FOOTER.size - 9:
                raise BagReadError(f"{path}: no MCAP footer at its end (a truncated or unfinished file)")
            if summary_start == 0:
                raise BagReadError(f"{path}: the MCAP file has no summary (an unindexed file cannot be played)")
            if not len(MAGIC) <= summary_start <= size - len(tail):
                raise BagReadError(f"{path}: the footer points outside the file (damaged)")
            handle.seek(summary_start)
            summary = handle.read(size - summary_start)
    except OSError as exc:
        raise BagReadError(f"cannot read {path}: {exc.strerror or exc}") from None
    if summary_crc and crc32(summary[: -len(MAGIC) - 4]) != summary_crc:
        raise BagReadError(f"{path}: the summary is damaged (CRC mismatch)")
    try:
        return parse_summary(path, summary, summary_start)
    except BagReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - whatever the mcap parser raises on bytes that are not what they claim
        raise BagReadError(f"{path}: the summary is damaged ({_describe(exc)})") from None


def parse_summary(path: Path, summary: bytes, summary_start: int) -> McapFile:
    schemas: dict[int, Schema] = {}
    channels: list[Channel] = []
    chunks: list[ChunkIndex] = []
    statistics = None
    for record in StreamReader(io.BytesIO(summary), skip_magic=True).records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels.append(record)
        elif isinstance(record, ChunkIndex):
            if not (
                len(MAGIC) <= record.chunk_start_offset
                and record.chunk_start_offset + record.chunk_length <= summary_start
            ):
                raise BagReadError(f"{path}: a chunk index points outside the data section (damaged)")
            chunks.append(record)
        elif isinstance(record, Statistics):
            statistics = record
        elif isinstance(record, Footer):
            break
    connections = {}
    for channel in channels:
        schema = schemas.get(channel.schema_id)
        if schema is None or channel.message_encoding != "cdr":
            raise BagReadError(f"{path}: topic {channel.topic!r} has no ROS 2 schema or is not CDR")
        qos = parse_qos(channel.metadata.get("offered_qos_profiles")) or RecordedQos()
        connections[channel.id] = Connection(channel.topic, schema.name, qos)
    counts = dict(statistics.channel_message_counts) if statistics is not None else None
    start: int | None
    if statistics is not None and statistics.message_count:
        start = statistics.message_start_time
    else:
        start = min((index.message_start_time for index in chunks), default=None)
    return McapFile(path, connections, chunks, counts, start)


def _read_chunk(handle: BinaryIO, mcap: McapFile, index: ChunkIndex) -> list[tuple[int, int, memoryview]]:
    """(log time, channel id, data) of each message of one chunk, in file order; BagReadError if damaged."""
    handle.seek(index.chunk_start_offset)
    try:
        record = memoryview(handle.read(index.chunk_length))
    except OSError as exc:
        raise BagReadError(f"cannot read {mcap.path}: {exc.strerror or exc}") from None
    where = f"chunk at byte {index.chunk_start_offset}"
    try:
        opcode, length = RECORD_HEAD.unpack_from(record)
        if opcode != Opcode.CHUNK or length != len(record) - RECORD_HEAD.size:
            raise BagReadError(f"{where}: not a chunk record")
        _, _, size, expected_crc = _CHUNK_FIELDS.unpack_from(record, 9)
        (name_length,) = struct.unpack_from("<I", record, 37)
        compression = bytes(record[41 : 41 + name_length]).decode()
        (stored,) = struct.unpack_from("<Q", record, 41 + name_length)
        data = record[49 + name_length :]
        if stored != len(data):
            raise BagReadError(f"{where}: its records' length is wrong")
        if compression == "zstd":
            data = memoryview(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
        elif compression == "lz4":
            data = memoryview(lz4.frame.decompress(data))
        elif compression:
            raise BagReadError(f"{where}: unknown compression {compression!r}")
        if len(data) != size:
            raise BagReadError(f"{where}: {len(data)} bytes of records, {size} announced")
        if expected_crc and crc32(data) != expected_crc:
            raise BagReadError(f"{where}: CRC mismatch")
        return _messages_in(data, mcap, index, where)
    except BagReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - struct.error, UnicodeDecodeError, zstd and lz4 errors, MemoryError of a huge size
        raise BagReadError(f"{where}: {_describe(exc)}") from None


def _messages_in(
    records: memoryview, mcap: McapFile, index: ChunkIndex, where: str
) -> list[tuple[int, int, memoryview]]:
    """The chunk's messages; one of an unknown channel, or outside the chunk's time span, is damage."""
    found = []
    position = 0
    while position < len(records):
        opcode, length = RECORD_HEAD.unpack_from(records, position)
        body = position + RECORD_HEAD.size
        if body + length > len(records):
            raise BagReadError(f"{where}: a record runs past the chunk's end")
        if opcode == Opcode.MESSAGE:
            channel, _, log_time, _ = _MESSAGE_FIELDS.unpack_from(records, body)
            if channel not in mcap.channels:
                raise BagReadError(f"{where}: a message of unknown channel {channel}")
            if not index.message_start_time <= log_time <= index.message_end_time:
                raise BagReadError(f"{where}: a message's time lies outside the chunk's")
            found.append((log_time, channel, records[body + _MESSAGE_FIELDS.size : body + length]))
        position = body + length
    return found


def _describe(exc: Exception) -> str:
    """An exception of a parser as one short line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:160]}" if text else type(exc).__name__


def _disagreements(metadata: BagMetadata, connections: list[Connection], counts: dict[Connection, int] | None) -> str:
    """What metadata.yaml says that the files contradict, in one line ('' when they agree)."""
    found = list(metadata.problems)
    in_files: dict[str, list[Connection]] = {}
    for connection in connections:
        in_files.setdefault(connection.topic, []).append(connection)
    for name, entry in metadata.topics.items():
        held = in_files.get(name)
        if not held:
            found.append(f"{name}: listed, not in the files")
            continue
        types = sorted({c.msgtype for c in held})
        if entry.msgtype is not None and types != [entry.msgtype]:
            found.append(f"{name}: type {entry.msgtype}, the files hold {', '.join(types)}")
        if counts is not None and entry.message_count is not None:
            count = sum(counts[c] for c in held)
            if count != entry.message_count:
                found.append(f"{name}: {entry.message_count} messages, the files hold {count}")
    found += [f"{name}: in the files, not listed" for name in in_files if name not in metadata.topics]
    if counts is not None and metadata.message_count is not None and metadata.message_count != sum(counts.values()):
        found.append(f"message_count {metadata.message_count}, the files hold {sum(counts.values())}")
    if not found:
        return ""
    return first_of(found, _SHOWN)
