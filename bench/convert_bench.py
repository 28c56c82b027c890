"""Converter speed against the bare PNG-decode bound on all cores.

Builds a Cityscapes-layout dataset of N full-size (2048×1024) frames in a
temporary folder: the real camera images of ../shared/data (aachen, hamburg)
as leftImg8bit, real network predictions (PIDNet colour PNGs) as predictions
and, converted to labelIds PNGs, as gtFine, real calibration JSON. Then, all
on a warm page cache and with one process per core:

- decode bound: only ``cv2.imread`` of the same PNGs a frame needs;
- ``convert``: the full conversion (decode, build, serialise, write the MCAP).

for each ``--images`` mode: ``raw`` (camera images decoded to rgb8), ``png`` (their PNG files stored as
they are: the bound reads them instead of decoding), ``none``; the ratio is the figure of merit (target
≥ 80 %), and with both ``raw`` and ``png`` the bench prints how much faster and smaller ``png`` is.
With colour predictions a second bound adds the palette lookup (colour → labelIds,
``labels.decode_labels``): work the prediction message needs and bare decoding
leaves out, so that ratio shows the converter's own overhead.
The converter's rate is its steady state, (N − n) / (t(N) − t(n)) for a
conversion of N and of n = 4 frames, because the decode bound's pool is also
started and warmed before its clock starts; the fixed cost per bag (pool
start, bag open and close), t(n) − n / rate, is printed beside it. Every time
is the best of three runs.

``--ablate disk`` replaces the bag file's writes by nothing (the bytes are still
built and copied), ``--ablate bag`` writes no message at all: what is left of
the gap to the bound is then the workers' and the parent's own work.
``--io buffered`` writes the bag through the page cache instead of with
``O_DIRECT`` (the same buffer and calls otherwise): what direct I/O buys.

Beside each rate: the CPU per frame of the whole conversion (parent and
workers, the workers' read from ``/proc`` before they exit) and of the parent
alone, also steady-state and the lowest of three runs. On a shared machine
CPU time is the steadier figure: other processes slow a run's wall clock far
more than they inflate its CPU time (2 cores / CPU per frame is then the rate
a quiet machine would give, when the conversion is CPU-bound).

    python bench/convert_bench.py [--frames 60] [--compress none|zstd] [--predictions color|labelIds|none]
                                  [--images raw png none] [--ablate disk|bag] [--io direct|buffered]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.bag import direct_file, writer  # noqa: E402
from mapval_ros.bag.convert import convert  # noqa: E402
from mapval_ros.bag.options import IMAGE_MODES, ConvertOptions  # noqa: E402
from mapval_ros.bag.workers import OrderedWorkers  # noqa: E402
from mapval_ros.dataset import VehicleState, read_label_png, write_vehicle  # noqa: E402
from mapval_ros.memory import keep_freed_buffers  # noqa: E402
from mapval_ros.validation.labels import decode_labels  # noqa: E402

SHARED = ROOT.parent / "shared" / "data" / "cityscapes"
#: Every time is the best of this many runs: the machine may be shared, and interference only slows.
REPEATS = 3


def build_dataset(root: Path, frames: int, prediction_encoding: str = "color") -> Path:
    images = sorted((SHARED / "leftImg8bit").glob("*.png"))
    predictions = sorted((SHARED / "pidnet_predictions").glob("*.png"))
    camera = SHARED / "camera" / "aachen_000001_000019_camera.json"
    if not images or not predictions or not camera.is_file():
        sys.exit(f"needs the real Cityscapes material in {SHARED}")
    root.mkdir(parents=True)
    label_pngs = []
    for k, path in enumerate(predictions):
        target = root / f"label_{k}.png"
        cv2.imwrite(str(target), read_label_png(path, "color"))
        label_pngs.append(target)
    for i in range(frames):
        name = f"benchcity_000000_{i:06d}"
        city = Path("train") / "benchcity"
        for folder, suffix, source in (
            ("leftImg8bit", "_leftImg8bit.png", images[i % len(images)]),
            ("gtFine", "_gtFine_labelIds.png", label_pngs[i % len(label_pngs)]),
            ("camera", "_camera.json", camera),
            (
                "predictions",
                "_prediction.png",
                (predictions if prediction_encoding == "color" else label_pngs)[i % len(predictions)],
            ),
        ):
            target = root / folder / city / f"{name}{suffix}"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        write_vehicle(
            root / "vehicle" / city / f"{name}_vehicle.json",
            VehicleState(49.87 + 1e-4 * i, 8.64, 10.0 * i % 360, 8.0, 0.02, 12.0),
        )
    return root


def _decode(files: list[tuple[str, int | None, bool]]) -> int:
    """Decode each file (``flag`` None: only read its bytes, as --images png does)."""
    total = 0
    for path, flag, palette in files:
        if flag is None:
            total += len(Path(path).read_bytes())
            continue
        image = cv2.imread(path, flag)
        total += (decode_labels(image, "color_bgr") if palette else image).nbytes
    return total


def decode_bound(root: Path, frames: int, images: str, workers: int, encoding: str, palette: bool = False) -> float:
    """Frames per second of only decoding each frame's PNGs (labels, prediction, image) in a pool.

    ``palette``: colour predictions are also looked up into labelIds.
    """
    jobs = []
    for i in range(frames):
        name = f"benchcity_000000_{i:06d}"
        files = [(str(root / "gtFine/train/benchcity" / f"{name}_gtFine_labelIds.png"), cv2.IMREAD_UNCHANGED, False)]
        if encoding != "none":
            files.append(
                (
                    str(root / "predictions/train/benchcity" / f"{name}_prediction.png"),
                    cv2.IMREAD_COLOR if encoding == "color" else cv2.IMREAD_UNCHANGED,
                    palette,
                )
            )
        if images != "none":  # decoded in the order the message needs, as the converter decodes; or only read
            files.append(
                (
                    str(root / "leftImg8bit/train/benchcity" / f"{name}_leftImg8bit.png"),
                    cv2.IMREAD_COLOR_RGB if images == "raw" else None,
                    False,
                )
            )
        jobs.append(files)
    # The converter's malloc setting, so that the bound gets its buffer reuse too.
    with multiprocessing.get_context("fork").Pool(workers, initializer=keep_freed_buffers) as pool:
        pool.map(_decode, jobs[:workers])  # warm-up: workers started, files cached
        best = math.inf
        for _ in range(REPEATS):
            start = time.perf_counter()
            pool.map(_decode, jobs, chunksize=1)
            best = min(best, time.perf_counter() - start)
        return frames / best


def convert_time(root: Path, out: Path, images: str, compress: str, encoding: str):
    """Seconds of one conversion into a new folder, removed afterwards, untimed.

    Not ``--force`` into the same folder: that would time deleting the previous
    run's bag too (87 ms for a 120-frame, 500 MB bag, against 3.5 ms for 4 frames),
    which grows with the frames and so would be counted as per-frame work.
    """
    shutil.rmtree(out, ignore_errors=True)
    options = ConvertOptions(
        out=out,
        predictions=None if encoding == "none" else root / "predictions",
        prediction_encoding="labelIds" if encoding == "none" else encoding,
        images=images,
        compress=compress,
    )
    before = resource.getrusage(resource.RUSAGE_SELF)
    start = time.perf_counter()
    [summary] = convert(root, options, progress=False)
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_SELF)
    shutil.rmtree(out)
    parent = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return seconds, parent, WORKER_CPU.pop(), summary


#: CPU seconds of each conversion's workers, appended when its pool closes.
WORKER_CPU: list[float] = []


def _close_counting_cpu(close):
    """OrderedWorkers.close that first reads its workers' CPU time (user + system) from /proc."""
    tick = os.sysconf("SC_CLK_TCK")

    def counting(self) -> None:
        total = 0.0
        for process in self._processes:
            with open(f"/proc/{process.pid}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        WORKER_CPU.append(total)
        close(self)

    return counting


def convert_rate(root: Path, small: Path, out: Path, images: str, compress: str, encoding: str) -> dict[str, float]:
    """Steady-state frames/s, fixed cost per bag (s), CPU ms per frame (all, parent), bag size (MB)."""
    best = {"small": (math.inf,) * 3, "full": (math.inf,) * 3}
    for _ in range(REPEATS):
        for name, dataset in (("small", small), ("full", root)):
            seconds, parent, workers, summary = convert_time(dataset, out / name, images, compress, encoding)
            best[name] = tuple(min(a, b) for a, b in zip(best[name], (seconds, parent + workers, parent), strict=True))
            if name == "small":
                frames_small = summary.frames
            else:
                frames_full, size = summary.frames, summary.size_bytes
    (t_small, cpu_small, parent_small), (t_full, cpu_full, parent_full) = best["small"], best["full"]
    added = frames_full - frames_small
    rate = added / (t_full - t_small)
    return {
        "rate": rate,
        "fixed": t_small - frames_small / rate,
        "cpu_ms": 1000 * (cpu_full - cpu_small) / added,
        "parent_ms": 1000 * (parent_full - parent_small) / added,
        "size_mb": size / 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--compress", default="none", choices=("none", "zstd"))
    parser.add_argument(
        "--predictions",
        default="color",
        choices=("color", "labelIds", "none"),
        help="encoding of the prediction PNGs (colour: PIDNet's own; labelIds: the same, converted; "
        "none: no predictions)",
    )
    parser.add_argument(
        "--images",
        nargs="+",
        default=list(IMAGE_MODES),
        choices=IMAGE_MODES,
        help="the --images modes to measure (default: all)",
    )
    parser.add_argument("--ablate", choices=("disk", "bag"), help="measure without the disk writes, or without the bag")
    parser.add_argument(
        "--io",
        choices=("direct", "buffered"),
        default="direct",
        help="write the bag with O_DIRECT (the converter's way) or through the page cache",
    )
    args = parser.parse_args()
    if args.io == "buffered" and hasattr(os, "O_DIRECT"):
        del os.O_DIRECT  # DirectFile then writes the same buffer through the page cache
    if args.ablate == "disk":
        direct_file.DirectFile._pwrite = lambda self, views, offset: None
    elif args.ablate == "bag":
        writer.BagWriter.write = lambda self, channel, timestamp, data, crc=None: None
    OrderedWorkers.close = _close_counting_cpu(OrderedWorkers.close)
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="convert_bench.") as tmp:
        root = build_dataset(Path(tmp) / "cityscapes", args.frames, args.predictions)
        small = build_dataset(Path(tmp) / "small", 4, args.predictions)
        print(
            f"{args.frames} frames 2048×1024 (image, labelIds, {args.predictions} prediction), {workers} cores, "
            f"compress {args.compress}, {args.io} I/O" + (f", ablated: {args.ablate}" if args.ablate else "")
        )
        convert_time(root, Path(tmp) / "warm", "raw", args.compress, args.predictions)  # page cache, imports
        measured = {}
        for images in args.images:
            bound = decode_bound(root, args.frames, images, workers, args.predictions)
            result = convert_rate(root, small, Path(tmp) / "bags", images, args.compress, args.predictions)
            rate, size = result["rate"], result["size_mb"]
            measured[images] = rate, size, result["cpu_ms"]
            line = (
                f"--images {images:4}: convert {rate:6.1f} frames/s (+ {result['fixed']:.2f} s per bag), "
                f"CPU per frame {result['cpu_ms']:6.1f} ms (parent {result['parent_ms']:4.1f} ms), decode bound "
                f"{bound:6.1f} frames/s, ratio {100 * rate / bound:5.1f} %"
            )
            if args.predictions == "color":
                with_palette = decode_bound(root, args.frames, images, workers, args.predictions, palette=True)
                line += (
                    f" (bound with the palette lookup {with_palette:6.1f} frames/s,"
                    f" ratio {100 * rate / with_palette:5.1f} %)"
                )
            print(f"{line}, bag {size:7.1f} MB", flush=True)
        if "raw" in measured and "png" in measured:
            (raw_rate, raw_size, raw_cpu), (png_rate, png_size, png_cpu) = measured["raw"], measured["png"]
            print(
                f"png against raw: {png_rate / raw_rate:.2f}× the frames/s, {raw_cpu / png_cpu:.2f}× less CPU per "
                f"frame, {png_size / raw_size:.2f}× the bag size"
            )


if __name__ == "__main__":
    main()
