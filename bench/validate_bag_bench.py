"""``mapval validate --bag`` speed: frames per second on 2048×1024 frames, raw ``Image`` against PNG
``CompressedImage`` segmentation, one bag in one process and several bags in worker processes.

    python bench/validate_bag_bench.py [--frames 200] [--distinct 6] [--workers 2] [--repeat 2]

The bags are made here from the sample in ``bags/`` (its 512×256 predictions scaled ×4 with
nearest-neighbour, so they stay label images, and the camera_info of the calibrated 2048×1024
camera): ``--distinct`` of its frames cycled to ``--frames`` frames at 10 Hz, each frame its name,
fix, heading, camera_info and segmentation, as a recorded drive has them. The raw and the PNG bag
are timed alternately (``--repeat`` times each), each round followed by the PNG decoder alone
(``cv2.imdecode`` of the same PNGs on 1 and on 2 threads: the bound of the PNG bag's rate), so all
see the same load; then, for each kind, ``--workers`` copies of the bag in ``--workers`` processes
against the same copies one after the other in one process. Each figure is frames over the wall
time of the library call (the bag's reading and validating included; with workers, their start too:
a pool, its imports, each worker's map), with the CPU time per frame of the one process beside it;
the load average is printed before and after, because on a shared machine the wall time measures the neighbours too.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.bag import messages as msgs  # noqa: E402
from mapval_ros.bag.offline import bag_topics  # noqa: E402
from mapval_ros.bag.plan import START_NS  # noqa: E402
from mapval_ros.bag.recording import Recording  # noqa: E402
from mapval_ros.bag.validate_bags import BagJob, validate_bags  # noqa: E402
from mapval_ros.runtime.params_file import settings_from_files  # noqa: E402
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION  # noqa: E402

SAMPLE = ROOT / "bags" / "darmstadt"
MAP = ROOT / "bags" / "town.osm"
TOPICS = bag_topics({})
SIZE = (2048, 1024)


def _sample_frames(distinct: int) -> list[dict[str, object]]:
    """The first ``distinct`` frames of the sample: their messages by input key."""
    keys = {topic: key for key, topic in TOPICS.items()}
    frames: dict[int, dict[str, object]] = {}
    for topic, ns, msg in Recording(SAMPLE).messages(set(keys) - {TOPICS["image"]}):
        frames.setdefault(ns, {})[keys[topic]] = msg
    return [frames[ns] for ns in sorted(frames)[:distinct]]


def make_bag(path: Path, frames: list[dict[str, object]], count: int, png: bool) -> None:
    """``count`` frames at 10 Hz cycling through ``frames``, the segmentation at 2048×1024 (raw or PNG)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    intrinsic = EXAMPLE_CALIBRATION["intrinsic"]
    k = [intrinsic["fx"], 0.0, intrinsic["u0"], 0.0, intrinsic["fy"], intrinsic["v0"], 0.0, 0.0, 1.0]
    labels = []
    for frame in frames:
        image = frame["segmentation"]
        small = image.data.reshape(image.height, image.width)
        labels.append(cv2.resize(small, SIZE, interpolation=cv2.INTER_NEAREST))
    encoded = [cv2.imencode(".png", big)[1].reshape(-1) for big in labels] if png else []
    seg_type = msgs.COMPRESSED_IMAGE if png else msgs.IMAGE
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            key: writer.add_connection(TOPICS[key], msgtype, typestore=msgs.TYPESTORE)
            for key, msgtype in (
                ("frame_name", msgs.STRING),
                ("fix", msgs.NAV_SAT_FIX),
                ("heading", msgs.IMU),
                ("camera_info", msgs.CAMERA_INFO),
                ("segmentation", seg_type),
            )
        }
        for i in range(count):
            ns = START_NS + i * 100_000_000
            j = i % len(frames)
            frame = frames[j]
            stamp = msgs.stamp(ns)
            for key in ("fix", "heading", "camera_info"):
                message = frame[key]
                message.header.stamp = stamp
                if key == "camera_info":
                    message.width, message.height, message.k = SIZE[0], SIZE[1], np.array(k)
                writer.write(conns[key], ns, bytes(msgs.serialize(message)))
            writer.write(conns["frame_name"], ns, bytes(msgs.serialize(msgs.frame_name(f"bench_{i:06d}_000019"))))
            header = msgs.header(ns, msgs.FRAME_OPTICAL)
            if png:
                seg = msgs.CompressedImage(header, "mono8; png compressed mono8", encoded[j])
            else:
                seg = msgs.Image(header, SIZE[1], SIZE[0], "mono8", 0, SIZE[0], labels[j].reshape(-1))
            writer.write(conns["segmentation"], ns, bytes(msgs.serialize(seg)))


def decoder_rate(frames: list[dict[str, object]], count: int, threads: int) -> float:
    """Frames/s of ``cv2.imdecode`` alone on the bench's label PNGs, ``threads`` at once (as the read-ahead has)."""
    from concurrent.futures import ThreadPoolExecutor

    encoded = []
    for frame in frames:
        image = frame["segmentation"]
        big = cv2.resize(image.data.reshape(image.height, image.width), SIZE, interpolation=cv2.INTER_NEAREST)
        encoded.append(cv2.imencode(".png", big)[1].reshape(-1))
    with ThreadPoolExecutor(threads) as pool:
        start = time.perf_counter()
        for _ in pool.map(lambda i: cv2.imdecode(encoded[i % len(encoded)], cv2.IMREAD_UNCHANGED), range(count)):
            pass
        return count / (time.perf_counter() - start)


def timed(jobs: list[BagJob], workers: int) -> tuple[int, float, float]:
    """(frames, wall s, this process's CPU s) of validating ``jobs`` (worker processes' CPU not included)."""
    wall, cpu = time.perf_counter(), time.process_time()
    frames = sum(1 for validate in validate_bags(jobs, workers, lambda result: None, lambda: False) if validate())
    return frames, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--distinct", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {os.cpu_count()} CPUs")
    settings = settings_from_files([SAMPLE / "mapval_params.yaml"], {"map_file": str(MAP)})
    with tempfile.TemporaryDirectory(prefix="validate_bag_bench.") as work:
        frames = _sample_frames(args.distinct)
        bags = {}
        for kind in ("raw", "png"):
            bags[kind] = Path(work) / kind
            make_bag(bags[kind], frames, args.frames, png=kind == "png")
        size = {kind: sum(f.stat().st_size for f in path.iterdir()) / 2**20 for kind, path in bags.items()}
        print(
            f"{args.frames} frames 2048x1024 ({args.distinct} distinct); bag sizes: raw {size['raw']:.0f} MiB, "
            f"png {size['png']:.0f} MiB"
        )
        job = {kind: BagJob(path, settings, MAP, "auto", TOPICS) for kind, path in bags.items()}
        timed([job["raw"]], 1)  # warm: the map opened, the page cache filled, the validator's tables built once
        print("one bag, one process (frames/s over wall; CPU ms per frame):")
        for _ in range(args.repeat):
            for kind in ("raw", "png"):
                n, wall, cpu = timed([job[kind]], 1)
                print(f"  {kind:4s} {n / wall:7.1f} frames/s   {1e3 * cpu / n:6.2f} ms CPU/frame")
            rates = [decoder_rate(frames, args.frames, threads) for threads in (1, 2)]
            print(f"  PNG decoder alone: {rates[0]:7.1f} frames/s on 1 thread, {rates[1]:7.1f} on 2")
        print(f"{args.workers} bags ({args.workers * args.frames} frames), one process after the other or at once:")
        for kind in ("raw", "png"):
            copies = []
            for i in range(args.workers):
                shutil.copytree(bags[kind], Path(work) / f"{kind}{i}")
                copies.append(BagJob(Path(work) / f"{kind}{i}", settings, MAP, "auto", TOPICS))
            for _ in range(args.repeat):
                for workers in (1, args.workers):
                    n, wall, _ = timed(copies, workers)
                    print(f"  {kind:4s} {workers} process(es): {n / wall:7.1f} frames/s")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
