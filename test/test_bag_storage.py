"""The converter's bag writer (rosbags' Writer, streaming MCAP storage, DirectFile) and its worker processes."""
from __future__ import annotations

import multiprocessing
import operator
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

from mapval_ros.bag import messages as msgs
from mapval_ros.bag.storage import LARGE_MESSAGE_BYTES, BagWriter, DirectFile
from mapval_ros.bag.workers import OrderedWorkers, WorkerError
from test_convert import PROJECT_ROOT, make_dataset

#: Around the size at which a message gets a chunk of its own, and one larger than DirectFile's buffer.
SIZES = (10, LARGE_MESSAGE_BYTES + 7, 5, 3 * LARGE_MESSAGE_BYTES, LARGE_MESSAGE_BYTES - 1, LARGE_MESSAGE_BYTES,
         DirectFile.BUFFER_BYTES + 4099, 100)


def _payloads(sizes=SIZES) -> list[bytes]:
    rng = np.random.default_rng(7)
    return [rng.bytes(n) for n in sizes]


def _write(writer_class, path: Path, payloads: list[bytes], compress: bool = False) -> None:
    writer = writer_class(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    image = writer.add_connection("/image", msgs.IMAGE, typestore=msgs.TYPESTORE)
    fix = writer.add_connection("/fix", msgs.NAV_SAT_FIX, typestore=msgs.TYPESTORE)
    for i, data in enumerate(payloads):
        writer.write(image if len(data) > 1000 else fix, 1_000 + 10 * i, data)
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


@pytest.mark.parametrize("first_large", [False, True])
def test_streaming_storage_reads_back_like_rosbags_own(tmp_path: Path, io_mode: str, first_large: bool) -> None:
    payloads = _payloads()
    if first_large:  # the pending chunk holds only schemas and channels when the first large message comes
        payloads = payloads[1:] + payloads[:1]
    _write(BagWriter, tmp_path / "ours", payloads)
    _write(Writer, tmp_path / "theirs", payloads)
    ours = _rosbags_messages(tmp_path / "ours")
    assert ours == _rosbags_messages(tmp_path / "theirs")
    assert [data for _, _, data in ours] == payloads
    assert [ns for _, ns, _ in ours] == [1_000 + 10 * i for i in range(len(payloads))]

    mcap_file = tmp_path / "ours" / "ours.mcap"
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert [m.data for _, _, m in reader.iter_messages()] == payloads
    assert summary.statistics.message_count == len(payloads)
    assert (summary.statistics.message_start_time, summary.statistics.message_end_time) == (1_000, 1_000 + 10 * 7)
    large = sum(1 for data in payloads if len(data) >= LARGE_MESSAGE_BYTES)
    assert len(summary.chunk_indexes) >= large + 1
    for index in summary.chunk_indexes:
        assert index.message_start_time <= index.message_end_time
    with mcap_file.open("rb") as handle:  # every record in order, as a streaming reader meets them
        records = list(StreamReader(handle, validate_crcs=True).records)
    kinds = [type(r).__name__ for r in records]
    assert kinds.index("Schema") < kinds.index("Channel") < kinds.index("Message")
    assert kinds.count("Message") == len(payloads) and kinds[-1] == "Footer"


def test_compressed_bags_take_rosbags_path(tmp_path: Path) -> None:
    payloads = _payloads((10, 2 * LARGE_MESSAGE_BYTES, 30))
    _write(BagWriter, tmp_path / "z", payloads, compress=True)
    assert [data for _, _, data in _rosbags_messages(tmp_path / "z")] == payloads
    with (tmp_path / "z" / "z.mcap").open("rb") as handle:
        assert {index.compression for index in make_reader(handle).get_summary().chunk_indexes} == {"zstd"}


@pytest.mark.parametrize("sizes", [(0,), (1,), (DirectFile.BLOCK_BYTES,), (DirectFile.BUFFER_BYTES,),
                                   (3, DirectFile.BUFFER_BYTES - 3, 4096 * 3 + 1)])
def test_direct_file_writes_exactly_what_it_is_given(tmp_path: Path, io_mode: str, sizes) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"old")
    chunks = _payloads(sizes)
    out = DirectFile(path, b"head")
    if io_mode == "buffered":  # (with O_DIRECT available, a file system may still refuse it)
        assert not out.direct
    for chunk in chunks:
        assert out.write(memoryview(chunk)) == len(chunk)
    assert out.tell() == 4 + sum(sizes)
    out.close()
    out.close()  # closing twice is harmless
    assert path.read_bytes() == b"head" + b"".join(chunks)


def test_direct_file_discard_writes_nothing_more(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"")
    out = DirectFile(path, b"x" * 10)
    out.write(b"y" * 100)
    out.discard()
    assert path.stat().st_size == 0


def test_image_head_is_the_message_without_its_pixels() -> None:
    pixels = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    full = msgs.TYPESTORE.types[msgs.IMAGE](
        header=msgs.header(1_420_070_400_123_456_789, msgs.FRAME_OPTICAL), height=5, width=7, encoding="rgb8",
        is_bigendian=0, step=21, data=pixels.ravel())
    head = msgs.image_head(1_420_070_400_123_456_789, 5, 7, "rgb8")
    assert head + pixels.tobytes() == bytes(msgs.serialize(full))


@pytest.fixture
def workers():
    pool = OrderedWorkers(multiprocessing.get_context("forkserver"), 2, int)  # int(): an initializer that does nothing
    yield pool
    pool.terminate()


def test_workers_return_results_in_order_and_raise_errors(workers: OrderedWorkers) -> None:
    for i in range(7):
        workers.submit(operator.mul, i, i)
    assert [workers.result() for _ in range(7)] == [i * i for i in range(7)]
    workers.submit(int, "not a number")
    workers.submit(operator.add, 1, 2)
    with pytest.raises(ValueError, match="not a number"):
        workers.result()
    assert workers.result() == 3  # an error in one job leaves the worker serving
    workers.close()


def test_a_dead_worker_is_an_error_not_a_hang(workers: OrderedWorkers) -> None:
    workers.submit(os._exit, 3)
    with pytest.raises(WorkerError, match="exit code 3"):
        workers.result()


def test_unguarded_script_fails_instead_of_respawning_workers(tmp_path: Path) -> None:
    """A script that converts at import time: every worker re-runs it; that must end in an error, quickly."""
    make_dataset(tmp_path / "cs", frames=2)
    runs = tmp_path / "runs"
    runs.mkdir()
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import os, pathlib
        from mapval_ros.bag.convert import ConvertOptions, convert
        pathlib.Path({str(runs)!r}, str(os.getpid())).touch()  # one file per run of this script
        convert({str(tmp_path / 'cs')!r}, ConvertOptions(out=pathlib.Path({str(tmp_path / 'bags')!r})), progress=False)
    """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode != 0
    assert "WorkerError" in result.stderr and "__main__" in result.stderr
    assert len(list(runs.iterdir())) <= 3  # the script and at most its two workers, once each
    assert not list((tmp_path / "bags").glob("testcity*"))


@pytest.mark.parametrize("aligned", [True, False])
def test_direct_file_writes_large_data_uncopied_when_aligned(tmp_path: Path, io_mode: str, aligned: bool) -> None:
    """write_large writes the same bytes as write; from the caller's memory when address and position agree."""
    block = DirectFile.BLOCK_BYTES
    path = tmp_path / "f.bin"
    path.write_bytes(b"")
    memory = np.frombuffer(_payloads((6 * block,))[0], np.uint8).copy()
    out = DirectFile(path, b"head")
    out.write(b"x" * 1000)  # position 1004: 3092 bytes to the next block
    position = out.tell()
    start = (position - memory.ctypes.data) % block + (0 if aligned else 1)  # address ≡ position (mod block)
    data = memoryview(memory)[start:start + 4 * block + 17]
    assert out.write_large(data) == len(data)
    out.write_large(memoryview(b"small"))  # shorter than a block: copied
    assert out.tell() == position + len(data) + 5
    out.close()
    assert path.read_bytes() == b"head" + b"x" * 1000 + bytes(data) + b"small"
    # Uncopied: the whole blocks after the file's next block boundary, 3 of them here (4 blocks + 17 bytes
    # starting 3092 bytes before a boundary); unaligned, nothing.
    assert out.uncopied_bytes == (3 * block if aligned else 0)
