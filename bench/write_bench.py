"""What writing a bag costs on this machine: page cache against O_DIRECT, the decoders' slowdown, the writers.

1. Kernel CPU per MB of 4 MiB ``pwrite`` calls into a new file: buffered into
   fresh pages (after a pause, so memory freed earlier has been handed back to
   the host, as a VM with free-page reporting does), buffered into pages freed
   just before, and with ``O_DIRECT`` from one page-aligned buffer (what
   ``mapval_ros.bag.direct_file.DirectFile`` does).
2. Two processes decoding the real PNG predictions, alone and while a third
   process writes ``--rate`` MB/s with ``O_DIRECT``: the slowdown is what disk
   writes cost the decoders, a cost the converter's decode bound does not contain.
3. CPU per frame of writing a Cityscapes frame's messages (a 6 MiB image, two
   2 MiB label images, five small messages) into a ``DirectFile``: with
   ``mcap.writer.Writer`` (chunk CRCs, and with the data section's CRC as the
   converter writes it), and with ``mapval_ros.bag.writer.BagWriter`` given
   the images' CRCs (as the converter's workers compute them) or not.

    python bench/write_bench.py [--mb 600] [--rate 450] [--frames 80] [--dir bench-output-folder]
"""

from __future__ import annotations

import argparse
import mmap
import multiprocessing
import os
import resource
import sys
import tempfile
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
from mcap.writer import CompressionType, Writer

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.bag import messages as msgs  # noqa: E402
from mapval_ros.bag.direct_file import DirectFile  # noqa: E402
from mapval_ros.bag.writer import BagWriter  # noqa: E402
from mapval_ros.memory import keep_freed_buffers  # noqa: E402

PNGS = sorted((ROOT.parent / "shared" / "data" / "cityscapes" / "pidnet_predictions").glob("*.png"))
BLOCK = 4 << 20


def _buffer() -> mmap.mmap:
    buffer = mmap.mmap(-1, BLOCK)
    buffer.write(os.urandom(BLOCK))
    return buffer


def write_cost(path: Path, megabytes: int, direct: bool) -> float:
    """Kernel CPU milliseconds per MB of writing ``megabytes`` into a new file."""
    buffer = _buffer()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (os.O_DIRECT if direct else 0), 0o644)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_stime
    try:
        for k in range(megabytes * (1 << 20) // BLOCK):
            os.pwrite(fd, buffer, k * BLOCK)
    finally:
        os.close(fd)
    return 1000 * (resource.getrusage(resource.RUSAGE_SELF).ru_stime - before) / megabytes


def _decode(frames: int, results) -> None:
    cv2.setNumThreads(1)
    start = time.perf_counter()
    for k in range(frames):
        cv2.imread(str(PNGS[k % len(PNGS)]), cv2.IMREAD_COLOR)
    results.put(1000 * (time.perf_counter() - start) / frames)


def _write(path: Path, rate: float, stop) -> None:
    buffer = _buffer()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_DIRECT, 0o644)
    start, k = time.perf_counter(), 0
    while not stop.is_set():
        os.pwrite(fd, buffer, (k % 512) * BLOCK)  # a 2 GiB file, overwritten in a circle
        k += 1
        time.sleep(max(0.0, k * BLOCK / (rate * 1e6) - (time.perf_counter() - start)))
    os.close(fd)


def decode_ms(frames: int, writer_path: Path | None, rate: float) -> float:
    """Mean ms per PNG of two decoding processes, with a writer process beside them if ``writer_path``."""
    context = multiprocessing.get_context("spawn")
    stop, results = context.Event(), context.Queue()
    writer = None
    if writer_path is not None:
        writer = context.Process(target=_write, args=(writer_path, rate, stop))
        writer.start()
        time.sleep(0.5)
    decoders = [context.Process(target=_decode, args=(frames, results)) for _ in range(2)]
    for process in decoders:
        process.start()
    times = [results.get() for _ in decoders]
    for process in decoders:
        process.join()
    stop.set()
    if writer is not None:
        writer.join()
    return sum(times) / len(times)


#: One frame's messages: the RGB image, ground truth and prediction, then the small ones.
FRAME_SIZES = (6 << 20, 2 << 20, 2 << 20, 300, 300, 700, 600, 400)
WRITER_FRAMES = 60


def writer_ms(folder: Path, kind: str) -> float:
    """CPU ms (user + system) per frame of writing WRITER_FRAMES frames with one writer, best of three."""
    rng = np.random.default_rng(0)
    payloads = [rng.bytes(n) for n in FRAME_SIZES]
    crcs = [zlib.crc32(p) for p in payloads]
    best = float("inf")
    for run in range(3):
        target = folder / f"{kind}{run}"
        before = resource.getrusage(resource.RUSAGE_SELF)
        if kind.startswith("mcap"):
            out = DirectFile(target)
            writer = Writer(
                out, compression=CompressionType.NONE, enable_crcs=True, enable_data_crcs=kind == "mcap+data"
            )
            writer.start("ros2", "bench")
            schema = writer.register_schema(msgs.IMAGE, "ros2msg", msgs.type_description(msgs.IMAGE)[0].encode())
            channels = [writer.register_channel(f"/t{k}", "cdr", schema) for k in range(len(payloads))]
            for frame in range(WRITER_FRAMES):
                for channel, data in zip(channels, payloads, strict=True):
                    writer.add_message(channel, frame, data, frame)
            writer.finish()
            out.close()
        else:
            writer = BagWriter(target)
            description = msgs.type_description(msgs.IMAGE)
            channels = [
                writer.add_topic(f"/t{k}", msgs.IMAGE, [msgs.SENSOR_QOS], *description) for k in range(len(payloads))
            ]
            for frame in range(WRITER_FRAMES):
                for channel, data, crc in zip(channels, payloads, crcs, strict=True):
                    writer.write(channel, frame, data, crc if kind == "ours, CRCs given" else None)
            writer.close()
        after = resource.getrusage(resource.RUSAGE_SELF)
        cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
        best = min(best, 1000 * cpu / WRITER_FRAMES)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mb", type=int, default=600)
    parser.add_argument("--rate", type=float, default=450.0, help="MB/s of the writer beside the decoders")
    parser.add_argument("--frames", type=int, default=80, help="PNGs each decoder decodes")
    parser.add_argument("--dir", type=Path, default=None, help="folder on the file system to measure (default: /tmp)")
    args = parser.parse_args()
    if not PNGS:
        sys.exit(f"needs the real predictions in {ROOT.parent / 'shared/data/cityscapes/pidnet_predictions'}")
    if not hasattr(os, "O_DIRECT"):
        sys.exit("O_DIRECT is not available on this platform")
    with tempfile.TemporaryDirectory(prefix="write_bench.", dir=args.dir) as tmp:
        target = Path(tmp) / "data.bin"
        time.sleep(3)  # memory freed before this run is handed back to the host by now
        fresh = write_cost(target, args.mb, direct=False)
        target.unlink()
        reused = write_cost(target, args.mb, direct=False)  # into the pages the unlink just freed
        target.unlink()
        direct = write_cost(target, args.mb, direct=True)
        target.unlink()
        print(
            f"kernel CPU per MB written: buffered into fresh pages {fresh:.2f} ms, into just-freed pages "
            f"{reused:.2f} ms, O_DIRECT {direct:.3f} ms"
        )
        alone = decode_ms(args.frames, None, args.rate)
        beside = decode_ms(args.frames, target, args.rate)
        print(
            f"two PNG decoders: {alone:.2f} ms per PNG alone, {beside:.2f} ms beside an O_DIRECT writer at "
            f"{args.rate:.0f} MB/s ({100 * (beside / alone - 1):+.1f} %)"
        )
        keep_freed_buffers()  # as in the converter's parent
        kinds = ("mcap", "mcap+data", "ours", "ours, CRCs given")
        costs = {kind: writer_ms(Path(tmp), kind) for kind in kinds}
        print(
            "CPU per frame written (6 + 2 + 2 MiB and 5 small messages): "
            f"mcap Writer {costs['mcap']:.1f} ms (with the data CRC {costs['mcap+data']:.1f} ms), "
            f"BagWriter {costs['ours']:.1f} ms ({costs['ours, CRCs given']:.1f} ms given the images' CRCs)"
        )


if __name__ == "__main__":
    main()
