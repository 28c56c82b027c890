"""Cityscapes → one rosbag2 MCAP bag per city (rosbags ``Writer``, version 9, Jazzy typestore).

Why per city: each Cityscapes city was recorded with its own calibration, and a
bag carries one ``/tf_static`` and one ``mapval_params.yaml``; a city whose
frames disagree is converted with the most common calibration and a warning
that names the others.

Time: gtFine frames are single frames of separate snippets, so they get
synthetic times: sorted by frame name, frame k at ``START_NS + k / rate``. Every
message of a frame has that time as bag time and header stamp; ``/tf_static``
is written once, at the first frame's time. A frame skipped before decoding
(a file missing) takes no slot; one whose PNG turns out unreadable leaves a gap.

Work split: PNG decoding dominates, so worker processes over all cores
(``workers.OrderedWorkers``) decode each frame and put its messages, already
CDR-serialised, into a shared-memory slot, the pixels copied once; the parent
only writes those bytes in frame order, with a bounded number of frames (one
per slot) in flight. Image-sized messages go from the slot to the file
uncopied (``storage.DirectFile.write_large``) when the worker placed them at the
offset within a block that their place in the file has: :class:`_Placement`
predicts that place from the frames already written.

Nothing half-written: each bag is written into a temporary directory beside the
destination and renamed into place once complete; an error or Ctrl-C removes it.
"""
from __future__ import annotations

import ctypes
import math
import multiprocessing
import os
import shutil
import signal
import tempfile
import time
from collections import Counter, deque
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np
import yaml
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

from ..camera import CameraModel
from ..dataset import (CityscapesDataset, FrameRef, LABEL_ENCODINGS, find_predictions, read_image, read_label_png,
                       read_vehicle)
from ..errors import CalibrationError, DatasetError, MapvalError
from ..geo import GeoPose, yaw_to_quaternion
from ..localize.poses import read_poses
from ..progress import Progress
from . import messages as msgs
from .storage import BagWriter, DirectFile, address_of
from .workers import OrderedWorkers

#: Bag time of the first frame: 2015-01-01T00:00:00Z (fixed, so a conversion is reproducible byte for byte).
START_NS = 1_420_070_400 * 1_000_000_000
PARAMS_FILE = "mapval_params.yaml"
#: The node's name, the key of the parameters file.
NODE_NAME = "mapval_validator"
COMPRESSIONS = ("none", "zstd")


class BagError(MapvalError):
    """A conversion that cannot start or finish: existing output, bad options, a failed frame with --strict."""


@dataclass(frozen=True)
class TopicNames:
    """The topic of each stream; the defaults are those of the issue and the node."""

    image: str = "/camera/image_raw"
    camera_info: str = "/camera/camera_info"
    ground_truth: str = "/segmentation/ground_truth"
    prediction: str = "/segmentation/prediction"
    fix: str = "/gps/fix"
    fix_corrected: str = "/gps/fix_corrected"
    heading: str = "/gps/heading"
    twist: str = "/vehicle/twist"
    tf_static: str = "/tf_static"

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def with_overrides(self, overrides: dict[str, str]) -> "TopicNames":
        unknown = sorted(set(overrides) - set(self.keys()))
        if unknown:
            raise BagError(f"unknown topic key {', '.join(unknown)} (keys: {', '.join(self.keys())})")
        bad = [name for name in overrides.values() if not name.startswith("/") or " " in name]
        if bad:
            raise BagError(f"topic names must be absolute: {', '.join(bad)}")
        return replace(self, **overrides)


#: The message type of each stream, in the order a frame's messages are written.
TOPIC_TYPES = {
    "tf_static": msgs.TF_MESSAGE,
    "fix": msgs.NAV_SAT_FIX,
    "fix_corrected": msgs.NAV_SAT_FIX,
    "heading": msgs.IMU,
    "twist": msgs.TWIST_STAMPED,
    "camera_info": msgs.CAMERA_INFO,
    "image": msgs.IMAGE,
    "ground_truth": msgs.IMAGE,
    "prediction": msgs.IMAGE,
}


@dataclass(frozen=True)
class ConvertOptions:
    out: Path
    split: str = "all"
    cities: Sequence[str] | None = None
    predictions: Path | None = None
    prediction_encoding: str = "labelIds"
    poses: Path | None = None
    images: bool = True
    compress: str = "none"
    rate: float = 1.0
    force: bool = False
    strict: bool = False
    topics: TopicNames = TopicNames()
    workers: int = 0  # 0: one per core

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise BagError(f"--rate must be a positive number of frames per second, got {self.rate}")
        if self.compress not in COMPRESSIONS:
            raise BagError(f"--compress must be one of {', '.join(COMPRESSIONS)}, got {self.compress!r}")
        if self.prediction_encoding not in LABEL_ENCODINGS:
            raise BagError(f"prediction encoding must be one of {', '.join(LABEL_ENCODINGS)}")
        if self.workers < 0:
            raise BagError(f"workers must be ≥ 0, got {self.workers}")


@dataclass
class BagSummary:
    """What one city's conversion wrote, and what it left out and why."""

    city: str
    path: Path
    frames: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    size_bytes: int = 0
    skipped: list[tuple[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0


@dataclass(frozen=True)
class FrameJob:
    """Everything a worker needs to turn one frame into serialised messages (picklable)."""

    ref: FrameRef
    stamp_ns: int
    camera: CameraModel
    vehicle: tuple[float, float, float, float, float]  # lat, lon, yaw (ENU rad), speed, yaw rate
    prediction: Path | None
    prediction_encoding: str
    corrected: GeoPose | None
    images: bool


@dataclass(frozen=True)
class ImagePart:
    """An Image message as its CDR head and its decoded pixels, joined only where they are written.

    So the pixels are copied once, into the shared slot, instead of into a
    message, its CDR buffer and then the slot.
    """

    head: bytes
    pixels: np.ndarray

    @property
    def nbytes(self) -> int:
        return len(self.head) + self.pixels.nbytes

    def write_into(self, out: memoryview) -> None:
        out[:len(self.head)] = self.head
        np.copyto(np.frombuffer(out, np.uint8, self.pixels.nbytes, len(self.head)).reshape(self.pixels.shape),
                  self.pixels)

    def to_bytes(self) -> bytearray:
        out = bytearray(self.nbytes)
        self.write_into(memoryview(out))
        return out


#: The messages of one frame: (stream key, CDR bytes or an image still to be joined), in writing order.
FrameMessages = list[tuple[str, "bytes | ImagePart"]]


def encode_frame(job: FrameJob) -> FrameMessages:
    """Decode one frame's PNGs and build its messages (runs in a worker process).

    Pose messages come first, so an online consumer has the pose of time t when
    the images of time t arrive. A missing or undecodable file raises
    DatasetError naming it. CameraInfo describes the ground-truth image: the
    calibration is for Cityscapes' 2048×1024, and a smaller image (the same
    camera, resized) gets scaled intrinsics.
    """
    ref, ns = job.ref, job.stamp_ns
    labels = read_label_png(ref.label_ids, "labelIds")
    height, width = labels.shape
    lat, lon, yaw, speed, yaw_rate = job.vehicle
    out: FrameMessages = [("fix", _cdr(msgs.nav_sat_fix(ns, lat, lon)))]
    if job.corrected is not None:
        out.append(("fix_corrected", _cdr(msgs.nav_sat_fix(ns, job.corrected.lat, job.corrected.lon))))
    out.append(("heading", _cdr(msgs.heading_imu(ns, yaw_to_quaternion(yaw), yaw_rate))))
    out.append(("twist", _cdr(msgs.twist(ns, speed, yaw_rate))))
    camera = job.camera if job.camera.image_size == (width, height) else job.camera.scaled(width, height)
    out.append(("camera_info", _cdr(msgs.camera_info(ns, width, height, camera.fx, camera.fy, camera.u0, camera.v0))))
    if job.images:
        rgb = read_image(ref.image)
        if rgb.shape[:2] != labels.shape:
            raise DatasetError(f"{ref.image}: image is {rgb.shape[1]}×{rgb.shape[0]} but its labels "
                               f"{ref.label_ids} are {width}×{height}")
        out.append(("image", ImagePart(msgs.image_head(ns, height, width, "rgb8"), rgb)))
    out.append(("ground_truth", ImagePart(msgs.image_head(ns, height, width, "mono8"), labels)))
    if job.prediction is not None:
        predicted = read_label_png(job.prediction, job.prediction_encoding)
        out.append(("prediction", ImagePart(msgs.image_head(ns, *predicted.shape, "mono8"), predicted)))
    return out


def _cdr(msg: object) -> bytes:
    return bytes(msgs.serialize(msg))


def tf_static_message(camera: CameraModel, ns: int) -> object:
    """base_link → camera from the extrinsics (R = Rz·Ry·Rx, camera.py), camera → camera_optical fixed."""
    mount = msgs.transform(ns, msgs.FRAME_BASE, msgs.FRAME_CAMERA, camera.position,
                           msgs.rotation_to_quaternion(camera.rotation))
    optical = msgs.transform(ns, msgs.FRAME_CAMERA, msgs.FRAME_OPTICAL, (0.0, 0.0, 0.0),
                             msgs.rotation_to_quaternion(msgs.OPTICAL_IN_CAMERA))
    return msgs.tf_message([mount, optical])


def params_yaml(camera: CameraModel) -> str:
    """The node's parameters file: camera extrinsics (floats, as ROS parameter types are strict)."""
    params = {NODE_NAME: {"ros__parameters": {
        "camera": {name: float(getattr(camera, name)) for name in ("x", "y", "z", "roll", "pitch", "yaw")},
        "label_encoding": "labelIds",
    }}}
    head = ("# Camera extrinsics of this bag (Cityscapes vehicle frame: x forward, y left, z up, origin on the\n"
            "# ground below the rear axle; metres and radians). Load with: --ros-args --params-file <this file>\n")
    return head + yaml.safe_dump(params, sort_keys=False, default_flow_style=False)


def _calibration_key(camera: CameraModel) -> tuple[float, ...]:
    return tuple(getattr(camera, n) for n in ("fx", "fy", "u0", "v0", "x", "y", "z", "roll", "pitch", "yaw"))


_SHARED: memoryview | None = None  # the worker's view of the parent's frame slots
#: glibc's mallopt parameters and the values :func:`keep_freed_buffers` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES, _TRIM_THRESHOLD_BYTES = 32 << 20, 256 << 20


def keep_freed_buffers() -> None:
    """Let glibc reuse freed image-sized buffers instead of returning them to the kernel.

    By default glibc maps each multi-megabyte buffer (a decoded image, its CDR
    bytes, rosbags' chunk copies) with mmap and unmaps it when freed, so every
    frame faults in fresh zeroed pages again; on this 2-core VM that costs more
    than the copies themselves (bench/convert_bench.py without RGB: 56–59 % of
    the decode bound by default, 67–68 % with these thresholds). A process-wide
    setting: it only makes freed memory (≤ 256 MB) stay in the heap for reuse.
    Without glibc (no ``mallopt``) nothing changes.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)


def _init_worker(shared) -> None:
    """Workers leave Ctrl-C to the parent, which stops them and removes the partial bag.

    OpenCV runs single-threaded in a worker: the pool already uses every core,
    and more threads per process would only compete for them.
    """
    global _SHARED
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    keep_freed_buffers()
    _SHARED = memoryview(shared).cast("B")


def encode_frame_to_slot(job: FrameJob, offset: int, capacity: int, phases: dict[str, int]
                         ) -> list[tuple[str, int, int]] | list[tuple[str, bytes | bytearray]]:
    """:func:`encode_frame` into the shared slot at ``offset``: returns (key, start, length) per message.

    Megabytes of pixels then never go through a pipe (pickling and two copies
    per frame, measured at a third of the pool's throughput). A message whose
    key is in ``phases`` starts at a buffer offset ≡ ``phases[key]`` modulo the
    block size (see :class:`_Placement`). A frame larger than its slot (the PNG
    headers under-promised) returns its bytes instead.
    """
    messages = encode_frame(job)
    sizes = [len(part) if isinstance(part, bytes) else part.nbytes for _, part in messages]
    if sum(sizes) + len(phases) * DirectFile.BLOCK_BYTES > capacity:
        return [(key, part if isinstance(part, bytes) else part.to_bytes()) for key, part in messages]
    placed, cursor = [], offset
    for (key, part), size in zip(messages, sizes):
        if key in phases:
            cursor += (phases[key] - cursor) % DirectFile.BLOCK_BYTES
        if isinstance(part, bytes):
            _SHARED[cursor:cursor + size] = part
        else:
            part.write_into(_SHARED[cursor:cursor + size])
        placed.append((key, cursor, size))
        cursor += size
    return placed


def _png_size(path: Path | None) -> tuple[int, int] | None:
    """Width and height from a PNG's IHDR chunk (24 bytes read), or None if it is not a PNG."""
    if path is None:
        return None
    try:
        with open(path, "rb") as handle:
            head = handle.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def frame_bytes(job: FrameJob) -> int:
    """An upper bound of a frame's serialised size from its PNG headers (0 when a header is unreadable).

    Per image: its pixels, 256 bytes of message head, and a block for the place
    :func:`encode_frame_to_slot` may skip to align it.
    """
    sizes = [(_png_size(job.ref.label_ids), 1)]
    if job.images:
        sizes.append((_png_size(job.ref.image), 3))
    if job.prediction is not None:
        sizes.append((_png_size(job.prediction), 1))
    if any(size is None for size, _ in sizes):
        return 0
    return sum(w * h * channels + 256 + DirectFile.BLOCK_BYTES for (w, h), channels in sizes) + 4096  # + small messages


class Converter:
    """Converts the cities of one dataset, one after the other, each with its own worker pool.

    A pool per city, because its shared frame slots are sized for that city's images.
    """

    def __init__(self, dataset: CityscapesDataset, options: ConvertOptions,
                 warn: Callable[[str], None] = lambda text: None, progress: bool = True) -> None:
        self.dataset = dataset
        self.options = options
        self.warn = warn
        self.progress = progress
        self.predictions = find_predictions(options.predictions) if options.predictions else None
        self.poses = ({name: record.pose for name, record in read_poses(options.poses).items()}
                      if options.poses else None)

    def cities(self) -> list[str]:
        cities = list(self.options.cities) if self.options.cities else self.dataset.cities(self.options.split)
        if not cities:
            raise DatasetError(f"no cities in split {self.options.split!r} of {self.dataset.root}")
        return cities

    def run(self) -> list[BagSummary]:
        """Convert every city; refuses to start if any destination exists (unless ``force``)."""
        out = Path(self.options.out)
        cities = self.cities()
        existing = [str(out / c) for c in cities if (out / c).exists()]
        if existing and not self.options.force:
            raise BagError(f"{', '.join(existing)} exist(s); use --force to overwrite")
        out.mkdir(parents=True, exist_ok=True)
        keep_freed_buffers()
        return [self._convert_city(city, out / city) for city in cities]

    def _plan(self, city: str, summary: BagSummary) -> tuple[list[FrameJob], CameraModel | None]:
        """Check files, calibrations and vehicle JSON in the parent; return the frames to decode."""
        opts = self.options
        refs = self.dataset.frames(opts.split, [city])
        planned: list[tuple[FrameRef, CameraModel, tuple, Path | None]] = []
        for ref in refs:
            needed = {"gtFine labelIds": ref.label_ids, "camera JSON": ref.camera, "vehicle JSON": ref.vehicle}
            if opts.images:
                needed["leftImg8bit image"] = ref.image
            prediction = None
            if self.predictions is not None:
                prediction = self.predictions.get(ref.name)
                needed["prediction"] = prediction
            missing = [what for what, path in needed.items() if path is None]
            try:
                if missing:
                    raise DatasetError(f"missing {', '.join(missing)}")
                camera = CameraModel.from_json(ref.camera)
                state = read_vehicle(ref.vehicle)
            except (DatasetError, CalibrationError) as exc:
                self._skip(summary, ref.name, str(exc))
                continue
            pose = state.pose
            planned.append((ref, camera, (state.lat, state.lon, pose.yaw, state.speed, state.yaw_rate), prediction))
        if not planned:
            return [], None
        counts = Counter(_calibration_key(camera) for _, camera, _, _ in planned)
        reference_key = counts.most_common(1)[0][0]
        reference = next(camera for _, camera, _, _ in planned if _calibration_key(camera) == reference_key)
        odd = [ref.name for ref, camera, _, _ in planned if _calibration_key(camera) != reference_key]
        if odd:
            shown = ", ".join(odd[:8]) + (f" and {len(odd) - 8} more" if len(odd) > 8 else "")
            text = (f"{city}: {len(odd)} of {len(planned)} frames have a calibration that differs from the one "
                    f"in /tf_static and {PARAMS_FILE}: {shown} (their CameraInfo keeps their own intrinsics)")
            summary.warnings.append(text)
            self.warn(text)
        period_ns = 1e9 / opts.rate
        jobs = []
        for k, (ref, camera, vehicle, prediction) in enumerate(planned):
            corrected = self.poses.get(ref.name) if self.poses is not None else None
            jobs.append(FrameJob(ref, START_NS + round(k * period_ns), camera, vehicle, prediction,
                                 opts.prediction_encoding, corrected, opts.images))
        if self.poses is not None:
            unposed = sum(1 for job in jobs if job.corrected is None)
            if unposed:
                text = f"{city}: {unposed} of {len(jobs)} frames have no corrected pose in {opts.poses}"
                summary.warnings.append(text)
                self.warn(text)
        return jobs, reference

    def _skip(self, summary: BagSummary, name: str, reason: str) -> None:
        if self.options.strict:
            raise BagError(f"frame {name}: {reason} (--strict)")
        summary.skipped.append((name, reason))

    def _convert_city(self, city: str, dest: Path) -> BagSummary:
        started = time.monotonic()
        summary = BagSummary(city, dest)
        jobs, reference = self._plan(city, summary)
        if reference is None:
            raise BagError(f"{city}: no frame can be converted "
                           f"({'; '.join(f'{n}: {r}' for n, r in summary.skipped[:3])})")
        workers = self.options.workers or os.cpu_count() or 1
        slots = 2 * workers + 1  # frames in flight: keeps every worker busy, bounds memory
        capacity = max(frame_bytes(job) for job in jobs)
        # forkserver, not fork: a forked child of a process whose OpenCV thread pool has run can hang.
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])  # workers fork with the imports done: a fast start per city
        shared = context.RawArray("B", max(1, slots * capacity))
        pool = OrderedWorkers(context, workers, _init_worker, (shared,))
        tmp = Path(tempfile.mkdtemp(prefix=f".{city}.", suffix=".partial", dir=dest.parent))
        try:
            bag_dir = tmp / city
            view = memoryview(shared).cast("B")
            placement = _Placement(address_of(view))
            self._write_bag(pool, _FrameSlots(view, slots, capacity, placement), city, bag_dir,
                            jobs, reference, summary)
            pool.close()
            (bag_dir / PARAMS_FILE).write_text(params_yaml(reference))
            if dest.exists():  # only with --force (checked before starting)
                dest.rename(tmp / "replaced")
            bag_dir.rename(dest)
        finally:
            pool.terminate()
            shutil.rmtree(tmp, ignore_errors=True)
        summary.size_bytes = sum(p.stat().st_size for p in dest.iterdir() if p.is_file())
        summary.seconds = time.monotonic() - started
        return summary

    def _write_bag(self, pool: OrderedWorkers, slots: "_FrameSlots", city: str, bag_dir: Path, jobs: list[FrameJob],
                   reference: CameraModel, summary: BagSummary) -> None:
        opts = self.options
        keys = ["tf_static", "fix"] + (["fix_corrected"] if self.poses is not None else [])
        keys += ["heading", "twist", "camera_info"] + (["image"] if opts.images else []) + ["ground_truth"]
        keys += ["prediction"] if self.predictions is not None else []
        writer = BagWriter(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        if opts.compress == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        bar = Progress(len(jobs), label=f"convert {city}") if self.progress else None
        try:
            connections = {
                key: writer.add_connection(getattr(opts.topics, key), TOPIC_TYPES[key], typestore=msgs.TYPESTORE,
                                           offered_qos_profiles=[msgs.STATIC_QOS if key == "tf_static"
                                                                 else msgs.SENSOR_QOS])
                for key in keys
            }
            counts = dict.fromkeys(keys, 0)
            first_ns = jobs[0].stamp_ns
            writer.write(connections["tf_static"], first_ns, msgs.serialize(tf_static_message(reference, first_ns)))
            counts["tf_static"] += 1
            # Frame i uses slot i mod n; it is submitted after frame i − n was written, so its slot is free.
            pending: deque[tuple[int, FrameJob]] = deque()
            for i, job in enumerate(jobs):
                pool.submit(encode_frame_to_slot, job, (i % slots.count) * slots.capacity, slots.capacity,
                            slots.placement.phases(i))
                pending.append((i, job))
                if len(pending) >= slots.count:
                    self._write_frame(writer, connections, counts, summary, slots, pool, *pending.popleft())
                    if bar:
                        bar.update()
            while pending:
                self._write_frame(writer, connections, counts, summary, slots, pool, *pending.popleft())
                if bar:
                    bar.update()
        except BaseException:
            writer.abort()
            raise
        finally:
            if bar:
                bar.close()
        writer.close()
        summary.messages = {getattr(opts.topics, k): n for k, n in counts.items()}

    def _write_frame(self, writer: BagWriter, connections, counts, summary: BagSummary, slots: "_FrameSlots",
                     pool: OrderedWorkers, index: int, job: FrameJob) -> None:
        try:
            frame_messages = pool.result()
        except DatasetError as exc:
            self._skip(summary, job.ref.name, str(exc))
            return
        start = writer.file_position()
        large = {}
        for key, *where in frame_messages:
            data = slots.buffer[where[0]:where[0] + where[1]] if len(where) == 2 else where[0]
            writer.write(connections[key], job.stamp_ns, data)
            offset = writer.last_large_offset()
            if offset is not None:
                large[key] = offset
            counts[key] += 1
        slots.placement.observe(index, writer.file_position() - start, large)
        summary.frames += 1


class _Placement:
    """Where the next frames' large messages will start in the bag file, modulo a block.

    The frames of one bag have the same messages of the same sizes, so frame
    j's bytes lie (j − w) frame sizes after those of w, the last frame written;
    a worker that starts a message at that offset within a block lets the
    writer take it from the slot uncopied. A wrong guess (after a skipped
    frame, or from the first frame, which also carries the schemas) costs one
    copy, nothing else: the writer checks the alignment itself.
    """

    def __init__(self, base_address: int) -> None:
        self._base = base_address  # the parent's address of the slots' first byte
        self._last: tuple[int, int, dict[str, int]] | None = None  # frame index, its size, key → data offset

    def observe(self, index: int, size: int, offsets: dict[str, int]) -> None:
        """Frame ``index`` took ``size`` bytes of the file; its large messages' data start at ``offsets``."""
        self._last = (index, size, offsets)

    def phases(self, index: int) -> dict[str, int]:
        """key → the slot-buffer offset, modulo the block size, at which frame ``index``'s message should start."""
        if self._last is None:
            return {}
        written, size, offsets = self._last
        shift = (index - written) * size
        return {key: (offset + shift - self._base) % DirectFile.BLOCK_BYTES for key, offset in offsets.items()}


@dataclass(frozen=True)
class _FrameSlots:
    """The parent's view of the shared frame slots: ``count`` slots of ``capacity`` bytes."""

    buffer: memoryview
    count: int
    capacity: int
    placement: _Placement


def convert(root: str | Path, options: ConvertOptions, warn: Callable[[str], None] = lambda text: None,
            progress: bool = True) -> list[BagSummary]:
    """Convert the Cityscapes-layout dataset at ``root``: one bag per city under ``options.out``."""
    return Converter(CityscapesDataset(root), options, warn, progress).run()
