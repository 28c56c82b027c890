"""The bag writer (mcap record API, CRCs, single-message chunks) and DirectFile, read back by rosbags and mcap."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader

from mapval_ros.bag import messages as msgs
from mapval_ros.bag.direct_file import DirectFile
from mapval_ros.bag.writer import LARGE_MESSAGE_BYTES, BagWriter
from mapval_ros.image_messages.compressed_image import PNG_RGB8_FORMAT

#: Around the size at which a message gets a chunk of its own, and one larger than DirectFile's buffer.
SIZES = (
    10,
    LARGE_MESSAGE_BYTES + 7,
    5,
    3 * LARGE_MESSAGE_BYTES,
    LARGE_MESSAGE_BYTES - 1,
    LARGE_MESSAGE_BYTES,
    DirectFile.BUFFER_BYTES + 4099,
    100,
)


def _payloads(sizes=SIZES) -> list[bytes]:
    rng = np.random.default_rng(7)
    return [rng.bytes(n) for n in sizes]


def _write(path: Path, payloads: list[bytes], compress: bool = False, crcs: list[int | None] | None = None) -> None:
    writer = BagWriter(path, compress=compress)
    image = writer.add_topic("/image", msgs.IMAGE, [msgs.SENSOR_QOS], *msgs.type_description(msgs.IMAGE))
    fix = writer.add_topic("/fix", msgs.NAV_SAT_FIX, [msgs.STATIC_QOS], *msgs.type_description(msgs.NAV_SAT_FIX))
    for i, data in enumerate(payloads):
        writer.write(image if len(data) > 1000 else fix, 1_000 + 10 * i, data, crcs[i] if crcs else None)
    writer.close()


def _rosbags_messages(path: Path) -> list[tuple[str, int, bytes]]:
    with Reader(path) as reader:
        return [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages()]


@pytest.fixture(params=["direct", "buffered"])
def io_mode(request, monkeypatch) -> str:
    """Both ways DirectFile writes: O_DIRECT where the file system allows it, else through the page cache."""
    if request.param == "buffered":
        monkeypatch.delattr(os, "O_DIRECT", raising=False)
    elif not hasattr(os, "O_DIRECT"):
        pytest.skip("no O_DIRECT on this platform")
    return request.param


@pytest.mark.parametrize("compress", [False, True])
@pytest.mark.parametrize("first_large", [False, True])
def test_bag_reads_back_with_rosbags_and_mcap_crcs_checked(
    tmp_path: Path, io_mode: str, first_large: bool, compress: bool
) -> None:
    payloads = _payloads()
    if first_large:  # no small message before the first large one
        payloads = payloads[1:] + payloads[:1]
    _write(tmp_path / "bag", payloads, compress)
    ours = _rosbags_messages(tmp_path / "bag")
    assert [data for _, _, data in ours] == payloads
    assert [ns for _, ns, _ in ours] == [1_000 + 10 * i for i in range(len(payloads))]
    assert [topic for topic, _, _ in ours] == ["/image" if len(p) > 1000 else "/fix" for p in payloads]

    mcap_file = tmp_path / "bag" / "bag.mcap"
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, validate_crcs=True)
        summary = reader.get_summary()
        assert [m.data for _, _, m in reader.iter_messages()] == payloads
    assert summary.statistics.message_count == len(payloads)
    assert (summary.statistics.message_start_time, summary.statistics.message_end_time) == (1_000, 1_000 + 10 * 7)
    assert {index.compression for index in summary.chunk_indexes} == {"zstd" if compress else ""}
    large = sum(1 for data in payloads if len(data) >= LARGE_MESSAGE_BYTES)
    assert len(summary.chunk_indexes) >= large + 1
    with mcap_file.open("rb") as handle:  # every record in order, as a streaming reader meets them; every CRC checked
        records = list(StreamReader(handle, validate_crcs=True, emit_chunks=True).records)
    kinds = [type(r).__name__ for r in records]
    assert kinds.index("Schema") < kinds.index("Channel") < kinds.index("Chunk")
    assert kinds.count("Chunk") == len(summary.chunk_indexes) and kinds[-1] == "Footer"
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert all(chunk.uncompressed_crc != 0 for chunk in chunks)
    [data_end] = [r for r in records if isinstance(r, DataEnd)]
    assert data_end.data_section_crc == zlib.crc32(mcap_file.read_bytes()[: _offset_of_data_end(mcap_file)])
    footer = records[-1]
    assert isinstance(footer, Footer)
    summary_bytes = mcap_file.read_bytes()[footer.summary_start : -8 - 4]  # up to the footer's CRC field
    assert footer.summary_crc == zlib.crc32(summary_bytes)


def _offset_of_data_end(path: Path) -> int:
    """File offset of the DataEnd record (the data section's CRC covers everything before it)."""
    data = path.read_bytes()
    position = 8
    while data[position] != 0x0F:
        (length,) = struct.unpack_from("<Q", data, position + 1)
        position += 9 + length
    return position


def test_a_crc_given_by_the_caller_is_the_one_written(tmp_path: Path) -> None:
    """The converter's workers pass each image's CRC; a wrong one must show as a damaged chunk, not pass."""
    payloads = _payloads((10, 2 * LARGE_MESSAGE_BYTES))
    _write(tmp_path / "right", payloads, crcs=[None, zlib.crc32(payloads[1])])
    _write(tmp_path / "wrong", payloads, crcs=[None, zlib.crc32(payloads[1]) ^ 1])
    with (tmp_path / "right" / "right.mcap").open("rb") as handle:
        assert [m.data for _, _, m in make_reader(handle, validate_crcs=True).iter_messages()] == payloads
    with (tmp_path / "wrong" / "wrong.mcap").open("rb") as handle, pytest.raises(ValueError, match="crc"):
        list(make_reader(handle, validate_crcs=True).iter_messages())


def test_metadata_yaml_and_channels_say_what_rosbag2_says(tmp_path: Path) -> None:
    _write(tmp_path / "bag", _payloads((10, 20, 2 * LARGE_MESSAGE_BYTES)))
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["message_count"] == 3
    assert info["relative_file_paths"] == ["bag.mcap"] and info["files"][0]["message_count"] == 3
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000 and info["duration"]["nanoseconds"] == 20
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/fix"]["message_count"] == 2 and topics["/image"]["message_count"] == 1
    assert topics["/fix"]["topic_metadata"]["offered_qos_profiles"] == [msgs.STATIC_QOS]
    assert topics["/image"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    with (tmp_path / "bag" / "bag.mcap").open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        [metadata] = list(reader.iter_metadata())
    channels = {c.topic: c for c in summary.channels.values()}
    assert yaml.safe_load(channels["/fix"].metadata["offered_qos_profiles"]) == [msgs.STATIC_QOS]
    assert summary.schemas[channels["/image"].schema_id].name == msgs.IMAGE
    assert summary.schemas[channels["/image"].schema_id].encoding == "ros2msg"
    assert metadata.name == "rosbag2"
    assert yaml.safe_load(metadata.metadata["serialized_metadata"]) == info


def test_an_existing_bag_folder_is_not_overwritten(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "bag")


@pytest.mark.parametrize(
    "sizes",
    [(0,), (1,), (DirectFile.BLOCK_BYTES,), (DirectFile.BUFFER_BYTES,), (3, DirectFile.BUFFER_BYTES - 3, 4096 * 3 + 1)],
)
def test_direct_file_writes_exactly_what_it_is_given(tmp_path: Path, io_mode: str, sizes) -> None:
    path = tmp_path / "f.bin"
    chunks = _payloads(sizes)
    out = DirectFile(path)
    if io_mode == "buffered":  # (with O_DIRECT available, a file system may still refuse it)
        assert not out.direct
    out.write(b"head")
    for chunk in chunks:
        assert out.write(memoryview(chunk)) == len(chunk)
    assert out.tell() == 4 + sum(sizes)
    out.close()
    out.close()  # closing twice is harmless
    assert path.read_bytes() == b"head" + b"".join(chunks)


def test_direct_file_refuses_an_existing_file(tmp_path: Path) -> None:
    (tmp_path / "f.bin").write_bytes(b"keep")
    with pytest.raises(FileExistsError):
        DirectFile(tmp_path / "f.bin")
    assert (tmp_path / "f.bin").read_bytes() == b"keep"


def test_direct_file_discard_writes_nothing_more_even_with_its_buffer_still_in_use(tmp_path: Path) -> None:
    """After a failed write the traceback holds slices of the buffer: discarding must not raise BufferError."""
    path = tmp_path / "f.bin"
    out = DirectFile(path)
    out.write(b"y" * 100)
    held = out._view[:10]  # what a traceback of an interrupted write keeps alive
    out.discard()
    assert path.stat().st_size == 0 and bytes(held) == b"y" * 10


def test_image_heads_are_the_messages_without_their_payload() -> None:
    pixels = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    full = msgs.TYPESTORE.types[msgs.IMAGE](
        header=msgs.header(1_420_070_400_123_456_789, msgs.FRAME_OPTICAL),
        height=5,
        width=7,
        encoding="rgb8",
        is_bigendian=0,
        step=21,
        data=pixels.ravel(),
    )
    head = msgs.image_head(1_420_070_400_123_456_789, 5, 7, "rgb8")
    assert head + pixels.tobytes() == bytes(msgs.serialize(full))
    png = b"\x89PNG\r\n\x1a\n" + bytes(range(37))
    compressed = msgs.TYPESTORE.types[msgs.COMPRESSED_IMAGE](
        header=msgs.header(1_420_070_400_123_456_789, msgs.FRAME_OPTICAL),
        format=PNG_RGB8_FORMAT,
        data=np.frombuffer(png, np.uint8),
    )
    assert msgs.compressed_image_head(1_420_070_400_123_456_789, len(png)) + png == bytes(msgs.serialize(compressed))


@pytest.mark.parametrize("aligned", [True, False])
def test_direct_file_writes_large_data_uncopied_when_aligned(tmp_path: Path, io_mode: str, aligned: bool) -> None:
    """write_large writes the same bytes as write; from the caller's memory when address and position agree."""
    block = DirectFile.BLOCK_BYTES
    path = tmp_path / "f.bin"
    memory = np.frombuffer(_payloads((6 * block,))[0], np.uint8).copy()
    out = DirectFile(path)
    out.write(b"head" + b"x" * 1000)  # position 1004: 3092 bytes to the next block
    position = out.tell()
    start = (position - memory.ctypes.data) % block + (0 if aligned else 1)  # address ≡ position (mod block)
    data = memoryview(memory)[start : start + 4 * block + 17]
    assert out.write_large(data) == len(data)
    out.write_large(memoryview(b"small"))  # shorter than a block: copied
    assert out.tell() == position + len(data) + 5
    out.close()
    assert path.read_bytes() == b"head" + b"x" * 1000 + bytes(data) + b"small"
    # Uncopied: the whole blocks after the file's next block boundary, 3 of them here (4 blocks + 17 bytes
    # starting 3092 bytes before a boundary); unaligned, nothing.
    assert out.uncopied_bytes == (3 * block if aligned else 0)
