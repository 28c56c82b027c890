"""Converter speed against the bare PNG-decode bound on all cores.

Builds a Cityscapes-layout dataset of N full-size (2048×1024) frames in a
temporary folder: the real camera images of ../shared/data (aachen, hamburg)
as leftImg8bit, real network predictions (PIDNet colour PNGs) as predictions
and, converted to labelIds PNGs, as gtFine, real calibration JSON. Then, all
on a warm page cache and with one process per core:

- decode bound: only ``cv2.imread`` of the same PNGs a frame needs;
- ``convert``: the full conversion (decode, build, serialise, write the MCAP).

each with and without the RGB images; the ratio is the figure of merit (target ≥ 80 %).

    python bench/convert_bench.py [--frames 60] [--compress none|zstd]
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.bag.convert import ConvertOptions, convert  # noqa: E402
from mapval_ros.dataset import VehicleState, read_label_png, write_vehicle  # noqa: E402

SHARED = ROOT.parent / "shared" / "data" / "cityscapes"


def build_dataset(root: Path, frames: int) -> Path:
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
        for folder, suffix, source in (("leftImg8bit", "_leftImg8bit.png", images[i % len(images)]),
                                       ("gtFine", "_gtFine_labelIds.png", label_pngs[i % len(label_pngs)]),
                                       ("camera", "_camera.json", camera),
                                       ("predictions", "_prediction.png", predictions[i % len(predictions)])):
            target = root / folder / city / f"{name}{suffix}"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        write_vehicle(root / "vehicle" / city / f"{name}_vehicle.json",
                      VehicleState(49.87 + 1e-4 * i, 8.64, 10.0 * i % 360, 8.0, 0.02, 12.0))
    return root


def _decode(files: list[tuple[str, int]]) -> int:
    return sum(cv2.imread(path, flag).nbytes for path, flag in files)


def decode_bound(root: Path, frames: int, images: bool, workers: int) -> float:
    """Frames per second of only decoding each frame's PNGs (labels, prediction, image) in a pool."""
    jobs = []
    for i in range(frames):
        name = f"benchcity_000000_{i:06d}"
        files = [(str(root / "gtFine/train/benchcity" / f"{name}_gtFine_labelIds.png"), cv2.IMREAD_UNCHANGED),
                 (str(root / "predictions/train/benchcity" / f"{name}_prediction.png"), cv2.IMREAD_COLOR)]
        if images:
            files.append((str(root / "leftImg8bit/train/benchcity" / f"{name}_leftImg8bit.png"), cv2.IMREAD_COLOR))
        jobs.append(files)
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        pool.map(_decode, jobs[:workers])  # warm-up: workers started, files cached
        start = time.perf_counter()
        pool.map(_decode, jobs, chunksize=1)
        return frames / (time.perf_counter() - start)


def convert_rate(root: Path, out: Path, images: bool, compress: str) -> tuple[float, float]:
    options = ConvertOptions(out=out, predictions=root / "predictions", prediction_encoding="color",
                             images=images, compress=compress, force=True)
    start = time.perf_counter()
    [summary] = convert(root, options, progress=False)
    seconds = time.perf_counter() - start
    return summary.frames / seconds, summary.size_bytes / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--compress", default="none", choices=("none", "zstd"))
    args = parser.parse_args()
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="convert_bench.") as tmp:
        root = build_dataset(Path(tmp) / "cityscapes", args.frames)
        print(f"{args.frames} frames 2048×1024 (image, labelIds, colour prediction), {workers} cores, "
              f"compress {args.compress}")
        convert_rate(root, Path(tmp) / "warm", False, args.compress)  # page cache, imports
        for images in (True, False):
            bound = decode_bound(root, args.frames, images, workers)
            rate, size = convert_rate(root, Path(tmp) / "bags", images, args.compress)
            what = "with RGB   " if images else "without RGB"
            print(f"{what}: convert {rate:6.1f} frames/s, decode bound {bound:6.1f} frames/s, "
                  f"ratio {100 * rate / bound:5.1f} %, bag {size:7.1f} MB")


if __name__ == "__main__":
    main()
