"""A rosbag2 bag, ``<dir>/<dir name>.mcap`` and ``metadata.yaml``, written with the mcap library's record API.

The ``.mcap`` is laid out as rosbag2's MCAP storage lays it out (profile
``ros2``, ``ros2msg`` schemas, ``cdr`` channels carrying their offered QoS,
the ``rosbag2`` metadata record), readable by ``ros2 bag``, rosbags, mcap and
Foxglove: header; the schemas and channels, before the first message; the
messages in chunks, each followed by its message indexes; DataEnd; a summary
(schemas, channels, statistics, chunk indexes, metadata index, summary
offsets); footer. Every chunk carries the CRC-32 of its records and DataEnd
that of the whole data section, so a reader can tell a bit flip.

Small messages collect in a chunk that is closed once it passes 1 MiB (what
rosbag2 and rosbags do). A message of at least :data:`LARGE_MESSAGE_BYTES`
(an image) is a chunk of its own, written from the caller's memory
(:meth:`DirectFile.write_large`), not copied into a chunk, a record and a
file buffer as ``mcap.writer.Writer`` does (``bench/write_bench.py``
compares the two); its caller may pass the CRC of its bytes (the converter's
workers compute it in parallel), which is combined with the CRCs of the record
heads instead of reading the message once more here.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

import zstandard
from isal.isal_zlib import crc32, crc32_combine
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .. import __version__
from .direct_file import DirectFile
from .metadata import bag_information, plain_yaml

#: A message this large gets a chunk of its own; smaller ones share a chunk closed once it passes this size.
LARGE_MESSAGE_BYTES = 1 << 20
MAGIC = b"\x89MCAP0\r\n"
LIBRARY = f"mapval_ros {__version__}"
#: Chunk record up to its records: opcode, length, start and end time, uncompressed size, CRC, compression
#: (a length-prefixed string) and the records' length.
_CHUNK_HEAD = struct.Struct("<BQQQQI")
#: Message record up to its data: opcode, length, channel id, sequence, log time, publish time.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")


class BagWriter:
    """Writes one bag into ``bag_dir`` (made here; must not exist): :meth:`add_topic`, :meth:`write`, :meth:`close`."""

    def __init__(self, bag_dir: Path, compress: bool = False) -> None:
        bag_dir.mkdir()
        self.bag_dir = bag_dir
        self.path = bag_dir / f"{bag_dir.name}.mcap"
        self._compression = "zstd" if compress else ""
        self._compressor = zstandard.ZstdCompressor() if compress else None
        self._file = DirectFile(self.path)
        self._crc = 0  # of the data section written so far
        self._topics: list[dict] = []  # metadata.yaml's topic_metadata, by channel id - 1
        self._schemas: dict[str, Schema] = {}
        self._channels: list[Channel] = []
        self._counts: dict[int, int] = {}
        self._start: int | None = None  # the earliest and the latest log time written
        self._end: int | None = None
        self._chunk = RecordBuilder()  # the pending chunk of small messages
        self._chunk_messages: dict[int, list[tuple[int, int]]] = {}
        self._chunk_times: tuple[int, int] | None = None
        self._chunk_indexes: list[ChunkIndex] = []
        self._emit(MAGIC)
        self._emit_record(Header("ros2", LIBRARY))

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[dict], msgdef: str, type_hash: str) -> int:
        """Register a topic before the first message; returns its channel id.

        ``offered_qos`` as rosbag2 records QoS profiles (metadata version 9),
        ``msgdef`` the ``ros2msg`` definition of ``msgtype``, ``type_hash`` its RIHS01 hash.
        """
        if self._start is not None:
            raise ValueError("topics are added before the first message")
        schema = self._schemas.get(msgtype)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, name=msgtype, encoding="ros2msg", data=msgdef.encode())
            self._schemas[msgtype] = schema
            self._emit_record(schema)
        qos_text = plain_yaml(list(offered_qos)).strip()
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding="cdr",
            schema_id=schema.id,
            metadata={"offered_qos_profiles": qos_text, "topic_type_hash": type_hash},
        )
        self._channels.append(channel)
        self._emit_record(channel)
        self._topics.append(
            {
                "name": topic,
                "type": msgtype,
                "serialization_format": "cdr",
                "offered_qos_profiles": list(offered_qos),
                "type_description_hash": type_hash,
            }
        )
        self._counts[channel.id] = 0
        return channel.id

    def file_position(self) -> int:
        """Bytes in the ``.mcap`` file so far (the pending chunk of small messages not counted)."""
        return self._file.tell()

    def write(
        self, channel: int, timestamp: int, data: bytes | bytearray | memoryview, crc: int | None = None
    ) -> int | None:
        """Write one message (log and publish time ``timestamp``); ``crc``, if given, is ``crc32(data)``.

        Returns the file offset of ``data`` if it went into a chunk of its own
        uncompressed (where :meth:`DirectFile.write_large` may take it from
        the caller's memory), else None.
        """
        if channel not in self._counts:
            raise ValueError(f"unknown channel {channel}")
        self._counts[channel] += 1
        self._start = timestamp if self._start is None else min(self._start, timestamp)
        self._end = timestamp if self._end is None else max(self._end, timestamp)
        view = memoryview(data).cast("B")
        if len(view) < LARGE_MESSAGE_BYTES:
            start, end = self._chunk_times or (timestamp, timestamp)
            self._chunk_times = (min(start, timestamp), max(end, timestamp))
            self._chunk_messages.setdefault(channel, []).append((timestamp, self._chunk.count))
            # The record head packed here, as for a large message: mcap's Message record takes ``bytes``, a copy.
            self._chunk.write(_MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(view), channel, 0, timestamp, timestamp))
            self._chunk.write(view)
            if self._chunk.count > LARGE_MESSAGE_BYTES:
                self._close_chunk()
            return None
        self._close_chunk()
        return self._write_single(channel, timestamp, view, crc32(view) if crc is None else crc)

    def close(self) -> None:
        """Write the summary and footer, then ``metadata.yaml``: the bag is complete."""
        self._close_chunk()
        metadata_yaml = self._metadata()
        metadata_start = self._file.tell()
        self._emit_record(
            Metadata(
                name="rosbag2",
                metadata={"serialized_metadata": plain_yaml(metadata_yaml["rosbag2_bagfile_information"])},
            )
        )
        metadata_index = MetadataIndex(offset=metadata_start, length=self._file.tell() - metadata_start, name="rosbag2")
        self._emit_record(DataEnd(data_section_crc=self._crc))

        summary_start = self._file.tell()
        summary = RecordBuilder()
        offsets = []
        groups = (
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, [metadata_index]),
        )
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=summary.count - group_start,
                )
            )
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_bytes = summary.end()
        self._file.write(summary_bytes)
        # The summary CRC covers the summary and the footer up to the CRC itself.
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        footer = RecordBuilder()
        Footer(
            summary_start=summary_start,
            summary_offset_start=summary_offset_start,
            summary_crc=crc32(footer_head, crc32(summary_bytes)),
        ).write(footer)
        self._file.write(footer.end() + MAGIC)
        self._file.close()
        (self.bag_dir / "metadata.yaml").write_text(plain_yaml(metadata_yaml))

    def abort(self) -> None:
        """Stop writing; the caller throws the directory away."""
        self._file.discard()

    def _write_single(self, channel: int, timestamp: int, data: memoryview, crc: int) -> int | None:
        """A chunk holding one message, then its message index and its chunk index entry."""
        message_head = _MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel, 0, timestamp, timestamp)
        records_size = len(message_head) + len(data)
        records_crc = crc32_combine(crc32(message_head), crc, len(data))
        if self._compressor is None:
            stored = records_size
        else:
            compressor = self._compressor.compressobj()
            compressed = compressor.compress(message_head) + compressor.compress(data) + compressor.flush()
            stored = len(compressed)
        compression = self._compression.encode()
        chunk_head = (
            _CHUNK_HEAD.pack(
                Opcode.CHUNK,
                8 + 8 + 8 + 4 + 4 + len(compression) + 8 + stored,
                timestamp,
                timestamp,
                records_size,
                records_crc,
            )
            + struct.pack("<I", len(compression))
            + compression
            + struct.pack("<Q", stored)
        )
        chunk_start = self._file.tell()
        offset = None
        if self._compressor is None:
            self._emit(chunk_head + message_head)
            offset = self._file.tell()
            self._file.write_large(data)
            self._crc = crc32_combine(self._crc, crc, len(data))
        else:
            self._emit(chunk_head + compressed)
        self._finish_chunk(chunk_start, timestamp, timestamp, {channel: [(timestamp, 0)]}, stored, records_size)
        return offset

    def _close_chunk(self) -> None:
        """Write the pending chunk of small messages, if it holds any."""
        if self._chunk_times is None:
            return
        records = self._chunk.end()
        stored = records if self._compressor is None else self._compressor.compress(records)
        start, end = self._chunk_times
        chunk_start = self._file.tell()
        self._emit_record(
            Chunk(
                compression=self._compression,
                data=stored,
                message_start_time=start,
                message_end_time=end,
                uncompressed_crc=crc32(records),
                uncompressed_size=len(records),
            )
        )
        self._finish_chunk(chunk_start, start, end, self._chunk_messages, len(stored), len(records))
        self._chunk_messages = {}
        self._chunk_times = None

    def _finish_chunk(
        self, chunk_start: int, start: int, end: int, messages: dict[int, list[tuple[int, int]]], stored: int, size: int
    ) -> None:
        """The chunk's message indexes (one per channel), and its entry for the summary's chunk indexes."""
        chunk_end = self._file.tell()
        offsets = {}
        for channel in sorted(messages):
            offsets[channel] = self._file.tell()
            self._emit_record(MessageIndex(channel_id=channel, records=messages[channel]))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_end - chunk_start,
                message_index_offsets=offsets,
                message_index_length=self._file.tell() - chunk_end,
                compression=self._compression,
                compressed_size=stored,
                uncompressed_size=size,
            )
        )

    def _statistics(self) -> Statistics:
        return Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=1,
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start or 0,
            message_end_time=self._end or 0,
            channel_message_counts=dict(self._counts),
        )

    def _metadata(self) -> dict:
        """``metadata.yaml`` of what was written."""
        return bag_information(self.path.name, self._topics, self._counts, self._start or 0, self._end or 0)

    def _emit(self, data: bytes | bytearray | memoryview) -> None:
        """Write bytes of the data section, keeping its CRC."""
        self._crc = crc32(data, self._crc)
        self._file.write(data)

    def _emit_record(self, record: McapRecord) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._emit(builder.end())
