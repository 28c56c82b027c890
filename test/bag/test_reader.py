"""bag.reader and bag.metadata on real converted bags, whole and damaged in the ways real files get damaged."""

from __future__ import annotations

import shutil
import struct
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from _datasets import make_dataset
from mapval_ros.bag.convert import convert
from mapval_ros.bag.metadata import BagReadError
from mapval_ros.bag.options import ConvertOptions
from mapval_ros.bag.reader import BagReader


@pytest.fixture(scope="module")
def source_bag(tmp_path_factory) -> Path:
    """3 frames whose images (1024×512 RGB, 1.5 MB) are chunks of their own; pose messages share chunks."""
    root = tmp_path_factory.mktemp("reader")
    make_dataset(root / "cs", frames=3, size=(1024, 512))
    convert(root / "cs", ConvertOptions(out=root / "bags", predictions=root / "cs" / "predictions"), progress=False)
    return root / "bags" / "testcity"


@pytest.fixture
def bag(source_bag: Path, tmp_path: Path) -> Path:
    """A copy to damage."""
    return Path(shutil.copytree(source_bag, tmp_path / "testcity"))


def played(reader: BagReader) -> list[tuple[str, int, bytes]]:
    return [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages(reader.connections, reader.start_time)]


def _chunk_of(bag: Path, topic: str) -> tuple[int, int]:
    """(offset, length) of the first chunk holding ``topic``."""
    with (bag / "testcity.mcap").open("rb") as handle:
        summary = make_reader(handle).get_summary()
    [channel] = [c.id for c in summary.channels.values() if c.topic == topic]
    index = next(i for i in summary.chunk_indexes if channel in i.message_index_offsets)
    return index.chunk_start_offset, index.chunk_length


#: A damaged length must not become an allocation: reading the small test bag stays far below this.
MAX_READ_ALLOCATION = 64 << 20


@dataclass
class _Peak:
    bytes: int = 0


@contextmanager
def _peak_allocation() -> Iterator[_Peak]:
    """The most memory Python held at once inside the block (tracemalloc: counts bytes, not seconds)."""
    peak = _Peak()
    tracemalloc.start()
    try:
        yield peak
    finally:
        peak.bytes = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()


def _edit(path: Path, offset: int, data: bytes) -> None:
    content = bytearray(path.read_bytes())
    content[offset : offset + len(data)] = data
    path.write_bytes(bytes(content))


def _footer_offset(bag: Path) -> int:
    return (bag / "testcity.mcap").stat().st_size - 8 - 29


def _summary_start(bag: Path) -> int:
    return struct.unpack_from("<Q", (bag / "testcity.mcap").read_bytes(), _footer_offset(bag) + 9)[0]


def _without_summary_crc(bag: Path) -> None:
    """What rosbags (and other writers) leave: summary CRC 0, so a damaged summary is only found by parsing it."""
    _edit(bag / "testcity.mcap", _footer_offset(bag) + 25, b"\0\0\0\0")


def _metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())


def _write_metadata(bag: Path, tree: dict) -> None:
    (bag / "metadata.yaml").write_text(yaml.safe_dump(tree))


def test_a_whole_bag_reads_as_rosbags_reads_it(source_bag: Path) -> None:
    reader = BagReader(source_bag)
    with Reader(source_bag) as theirs:
        assert played(reader) == [(c.topic, ns, bytes(data)) for c, ns, data in theirs.messages()]
    assert reader.damage.chunks == 0 and reader.disagreements == ""
    assert {c.topic: reader.message_counts[c] for c in reader.connections}["/gps/fix"] == 3
    tf = next(c for c in reader.connections if c.topic == "/tf_static")
    assert tf.qos.transient_local and tf.qos.depth == 1 and tf.qos.reliable


def test_start_time_and_topic_selection(source_bag: Path) -> None:
    reader = BagReader(source_bag)
    fix = [c for c in reader.connections if c.topic == "/gps/fix"]
    assert [(c.topic, ns - reader.start_time) for c, ns, _ in reader.messages(fix, reader.start_time + 10**9)] == [
        ("/gps/fix", 10**9),
        ("/gps/fix", 2 * 10**9),
    ]


def test_a_bit_flip_in_an_image_skips_its_chunk_and_nothing_else(source_bag: Path, bag: Path) -> None:
    whole = played(BagReader(source_bag))
    offset, length = _chunk_of(bag, "/camera/image_raw")
    path = bag / "testcity.mcap"
    _edit(path, offset + length // 2, bytes([path.read_bytes()[offset + length // 2] ^ 0x10]))
    reader = BagReader(bag)
    first_image = next(k for k, (topic, _, _) in enumerate(whole) if topic == "/camera/image_raw")
    assert played(reader) == whole[:first_image] + whole[first_image + 1 :]
    assert reader.damage.chunks == 1 and reader.damage.topics == {"/camera/image_raw"}
    assert "CRC mismatch" in reader.damage.first_reason


def test_a_bit_flip_in_a_chunk_of_small_messages_skips_that_chunk(source_bag: Path, bag: Path) -> None:
    offset, length = _chunk_of(bag, "/gps/fix")
    _edit(bag / "testcity.mcap", offset + length - 3, b"\xff")
    reader = BagReader(bag)
    topics = [topic for topic, _, _ in played(reader)]
    assert reader.damage.chunks == 1 and "/gps/fix" in reader.damage.topics
    assert topics.count("/gps/fix") == 2 and topics.count("/camera/image_raw") == 3


def test_a_record_length_flipped_inside_a_chunk_is_damage_not_an_allocation(bag: Path) -> None:
    """The chunk's CRC is removed first, so that the bad length itself has to be caught, quickly."""
    offset, _ = _chunk_of(bag, "/gps/fix")
    path = bag / "testcity.mcap"
    data = path.read_bytes()
    (name_length,) = struct.unpack_from("<I", data, offset + 37)
    records = offset + 49 + name_length
    _edit(path, offset + 33, b"\0\0\0\0")  # chunk CRC 0: not checked
    _edit(path, records + 1, struct.pack("<Q", 1 << 62))  # the first record's length
    with _peak_allocation() as peak:
        reader = BagReader(bag)
        played(reader)
    assert peak.bytes < MAX_READ_ALLOCATION
    assert reader.damage.chunks == 1 and "runs past" in reader.damage.first_reason


@pytest.mark.parametrize("size", [0, 8, 40])
def test_a_file_too_short_to_be_mcap_is_one_error(bag: Path, size: int) -> None:
    path = bag / "testcity.mcap"
    path.write_bytes(path.read_bytes()[:size])
    with pytest.raises(BagReadError, match="not an MCAP file"):
        BagReader(bag)


def test_a_truncated_file_is_an_error_naming_it(bag: Path) -> None:
    path = bag / "testcity.mcap"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(BagReadError, match="no MCAP footer.*truncated"):
        BagReader(bag)


def test_a_damaged_summary_is_found_by_its_crc_and_without_it_by_parsing(bag: Path) -> None:
    path = bag / "testcity.mcap"
    data = path.read_bytes()
    topic_at = data.index(b"/gps/fix", _summary_start(bag))
    _edit(path, topic_at + 1, b"\xff\xfe")  # not UTF-8 any more
    with pytest.raises(BagReadError, match="summary is damaged \\(CRC mismatch\\)"):
        BagReader(bag)
    _without_summary_crc(bag)
    with pytest.raises(BagReadError, match="summary is damaged \\(UnicodeDecodeError"):
        BagReader(bag)


def test_a_huge_length_in_the_summary_is_an_error_not_an_allocation(bag: Path) -> None:
    _without_summary_crc(bag)
    _edit(bag / "testcity.mcap", _summary_start(bag) + 1, struct.pack("<Q", 1 << 62))
    with _peak_allocation() as peak, pytest.raises(BagReadError, match="summary is damaged"):
        BagReader(bag)
    assert peak.bytes < MAX_READ_ALLOCATION


def test_a_chunk_index_pointing_outside_the_file_is_an_error(bag: Path) -> None:
    _without_summary_crc(bag)
    path = bag / "testcity.mcap"
    data = path.read_bytes()
    index = _summary_start(bag)
    while data[index] != 0x08:  # record after record, up to the first chunk index
        index += 9 + struct.unpack_from("<Q", data, index + 1)[0]
    _edit(path, index + 9 + 16 + 8, struct.pack("<Q", 1 << 40))  # its chunk length
    with pytest.raises(BagReadError, match="points outside"):
        BagReader(bag)


def test_metadata_counts_and_types_that_contradict_the_file_are_one_warning(source_bag: Path, bag: Path) -> None:
    tree = _metadata(bag)
    info = tree["rosbag2_bagfile_information"]
    info["message_count"] = "abc"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    topics["/gps/fix"]["message_count"] = 7
    topics["/gps/heading"]["topic_metadata"]["type"] = "sensor_msgs/msg/NavSatFix"
    topics["/vehicle/twist"]["topic_metadata"]["name"] = "/vehicle/ twist"
    _write_metadata(bag, tree)
    reader = BagReader(bag)
    assert played(reader) == played(BagReader(source_bag))  # the files are played as they are
    text = reader.disagreements
    assert "\n" not in text
    for part in (
        "message_count 'abc' is not a count",
        "invalid topic name '/vehicle/ twist'",
        "/gps/fix: 7 messages, the files hold 3",
        "/gps/heading: type sensor_msgs/msg/NavSatFix, the files hold sensor_msgs/msg/Imu",
    ):
        assert part in text
    assert "and 1 more" in text  # /vehicle/twist is in the files, not listed


@pytest.mark.parametrize(
    "text, match",
    [
        ("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: [mcap\n", "not valid YAML .*line"),
        ("just a string\n", "no rosbag2_bagfile_information"),
        ("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n", "storage 'sqlite3' is not supported"),
        ("rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: 5\n", "relative_file_paths"),
        (
            "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [../../etc/passwd]\n",
            "does not lie in the bag folder",
        ),
        (
            "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [other.mcap]\n",
            "cannot read .*other.mcap",
        ),
    ],
)
def test_unusable_metadata_is_one_line(bag: Path, text: str, match: str) -> None:
    (bag / "metadata.yaml").write_text(text)
    with pytest.raises(BagReadError, match=match) as error:
        BagReader(bag)
    assert "\n" not in str(error.value)


def test_metadata_that_is_not_utf8_or_missing(bag: Path, tmp_path: Path) -> None:
    (bag / "metadata.yaml").write_bytes(b"rosbag2_bagfile_information: \xff\xfe\n")
    with pytest.raises(BagReadError, match="not UTF-8"):
        BagReader(bag)
    with pytest.raises(BagReadError, match="no metadata.yaml"):
        BagReader(tmp_path)
    with pytest.raises(BagReadError, match="not a rosbag2 bag folder"):
        BagReader(tmp_path / "nothing")
