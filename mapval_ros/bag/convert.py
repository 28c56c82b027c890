"""Cityscapes → one rosbag2 MCAP bag per city: the conversion of each city, frame by frame, in order.

Why per city: each Cityscapes city was recorded with its own calibration, and
a bag carries one ``/tf_static`` and one ``mapval_params.yaml`` (``plan``).

Work split: PNG decoding dominates, so worker processes over all cores
(``workers.OrderedWorkers``) decode each frame and put its messages, already
CDR-serialised, into a shared-memory slot (``slots``); the parent only writes
those bytes in frame order (``writer.BagWriter``), with a bounded number of
frames (one per slot) in flight. ``/tf_static`` is written once, at the first
frame's time. A frame whose PNG turns out unreadable in a worker is skipped
and leaves a one-period gap.

Nothing half-written (``partial``): each bag is written into a hidden folder
beside the destination and renamed into place once complete; an error or
Ctrl-C removes it, and a city of which no frame could be converted is an error.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..dataset import CityscapesDataset, find_predictions
from ..errors import CalibrationError, DatasetError, Worded, first_of
from ..localize.poses import read_poses
from ..memory import keep_freed_buffers
from ..phases import phase
from ..progress import Progress
from ..validation.camera import CameraModel
from . import messages as msgs
from .direct_file import address_of
from .frames import PARAMS_FILE, FrameJob, params_yaml, tf_static_message
from .options import BagError, ConvertOptions
from .partial import PartialBag, clean_stale_partials
from .plan import plan_city
from .slots import FrameSlots, Placement, encode_frame_to_slot, frame_bytes, init_worker
from .workers import OrderedWorkers, stop_helpers
from .writer import BagWriter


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


class Converter:
    """Converts the cities of one dataset, one after the other, each with its own worker pool.

    A pool per city, because its shared frame slots are sized for that city's images.
    """

    def __init__(
        self,
        dataset: CityscapesDataset,
        options: ConvertOptions,
        warn: Callable[[str], None] = lambda text: None,
        progress: bool = True,
    ) -> None:
        self.dataset = dataset
        self.options = options
        self.warn = warn
        self.progress = progress
        self.predictions = find_predictions(options.predictions) if options.predictions else None
        self.poses = (
            {name: record.pose for name, record in read_poses(options.poses).items()} if options.poses else None
        )
        self.streams = options.streams(corrected=self.poses is not None)

    def cities(self) -> list[str]:
        cities = list(self.options.cities) if self.options.cities else self.dataset.cities(self.options.split)
        if not cities:
            raise DatasetError(f"no cities in split {self.options.split!r} of {self.dataset.root}")
        return cities

    def run(self) -> list[BagSummary]:
        """Convert every city; refuses to start if any destination exists (unless ``force``)."""
        out = Path(self.options.out)
        cities = self.cities()
        if out.is_dir():  # first, as a dead conversion with force may have left the bag it was replacing
            self._report_stale_partials(out)
        existing = [str(out / c) for c in cities if (out / c).exists()]
        if existing and not self.options.force:
            raise BagError(f"{', '.join(existing)} exist(s); use {{force}} to overwrite", parameters=("force",))
        out.mkdir(parents=True, exist_ok=True)
        keep_freed_buffers()
        return [self._convert_city(city, out / city) for city in cities]

    def _report_stale_partials(self, out: Path) -> None:
        stale = clean_stale_partials(out)
        removed = [s for s in stale if s.ours]
        if removed:
            restored = [s.restored for s in removed if s.restored]
            self.warn(
                Worded(
                    f"removed {len(removed)} partial bag folder(s) of interrupted conversions from {out} "
                    f"({sum(s.size_bytes for s in removed) / 1e6:.1f} MB)"
                    + "".join(f"; put back {bag}, which a conversion with {{force}} was replacing" for bag in restored),
                    ("force",) if restored else (),
                )
            )
        for unknown in (s for s in stale if not s.ours):
            self.warn(
                f"{unknown.path} ({unknown.size_bytes / 1e6:.1f} MB) looks like a partial bag but holds no "
                "lock file of mapval convert; left in place"
            )

    def _skip(self, summary: BagSummary, name: str, reason: str) -> None:
        if self.options.strict:
            template, parameters = (reason.template, reason.parameters) if isinstance(reason, Worded) else (reason, ())
            raise BagError(f"frame {name}: {template} ({{strict}})", parameters=(*parameters, "strict"))
        summary.skipped.append((name, reason))

    def _convert_city(self, city: str, dest: Path) -> BagSummary:
        started = time.monotonic()
        phase("planning")
        summary = BagSummary(city, dest)
        plan = plan_city(
            self.dataset,
            city,
            self.options,
            self.predictions,
            self.poses,
            lambda name, reason: self._skip(summary, name, reason),
        )
        for text in plan.warnings:
            summary.warnings.append(text)
            self.warn(text)
        if plan.reference is None:
            raise _no_frame(city, "no frame can be converted", summary)
        workers = self.options.workers or os.cpu_count() or 1
        slots = 2 * workers + 1  # frames in flight: keeps every worker busy, bounds memory
        capacity = max(frame_bytes(job) for job in plan.jobs)
        # forkserver, not fork: a forked child of a process whose OpenCV thread pool has run can hang.
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([init_worker.__module__])  # workers fork with the imports done
        shared = context.RawArray("B", max(1, slots * capacity))
        pool = OrderedWorkers(context, workers, init_worker, (shared,))
        partial = None
        try:
            phase("workers")  # started, maybe still importing
            partial = PartialBag(dest)
            bag_dir = partial.dir / city
            view = memoryview(shared).cast("B")
            self._write_bag(
                pool,
                FrameSlots(view, slots, capacity, Placement(address_of(view))),
                bag_dir,
                plan.jobs,
                plan.reference,
                summary,
            )
            pool.close()
            if summary.frames == 0:
                raise _no_frame(city, "no frame could be converted, no bag written", summary)
            (bag_dir / PARAMS_FILE).write_text(params_yaml(plan.reference))
            partial.commit(bag_dir)
        except OSError as exc:  # the machine, not the input: a full disk, an output folder that cannot be written
            raise OSError(exc.errno, f"cannot write the bag {dest}: {exc.strerror or exc}") from None
        finally:
            pool.terminate()
            if partial is not None:
                partial.remove()
        summary.size_bytes = sum(p.stat().st_size for p in dest.iterdir() if p.is_file())
        summary.seconds = time.monotonic() - started
        return summary

    def _write_bag(
        self,
        pool: OrderedWorkers,
        slots: FrameSlots,
        bag_dir: Path,
        jobs: list[FrameJob],
        reference: CameraModel,
        summary: BagSummary,
    ) -> None:
        writer = BagWriter(bag_dir, compress=self.options.compress == "zstd")
        bar = Progress(len(jobs), label=f"convert {summary.city}") if self.progress else None
        try:
            channels = {
                key: writer.add_topic(
                    topic,
                    msgtype,
                    [msgs.STATIC_QOS if key == "tf_static" else msgs.SENSOR_QOS],
                    *msgs.type_description(msgtype),
                )
                for key, (topic, msgtype) in self.streams.items()
            }
            counts = dict.fromkeys(channels, 0)
            first_ns = jobs[0].stamp_ns
            writer.write(channels["tf_static"], first_ns, msgs.serialize(tf_static_message(reference, first_ns)))
            counts["tf_static"] += 1
            # Frame i uses slot i mod n; it is submitted after frame i − n was written, so its slot is free.
            pending: deque[tuple[int, FrameJob]] = deque()
            for i, job in enumerate(jobs):
                pool.submit(
                    encode_frame_to_slot,
                    job,
                    (i % slots.count) * slots.capacity,
                    slots.capacity,
                    slots.placement.phases(i),
                )
                pending.append((i, job))
                if len(pending) >= slots.count:
                    self._write_frame(writer, channels, counts, summary, slots, pool, *pending.popleft())
                    if bar:
                        bar.update()
            while pending:
                self._write_frame(writer, channels, counts, summary, slots, pool, *pending.popleft())
                if bar:
                    bar.update()
            writer.close()
        except BaseException:
            writer.abort()
            raise
        finally:
            if bar:
                bar.close()
        summary.messages = {self.streams[key][0]: n for key, n in counts.items()}

    def _write_frame(
        self,
        writer: BagWriter,
        channels: dict[str, int],
        counts: dict[str, int],
        summary: BagSummary,
        slots: FrameSlots,
        pool: OrderedWorkers,
        index: int,
        job: FrameJob,
    ) -> None:
        try:
            frame_messages = pool.result()
        except (DatasetError, CalibrationError) as exc:
            self._skip(summary, job.ref.name, Worded.of(exc))
            return
        start = writer.file_position()
        large = {}
        for key, *where in frame_messages:
            if len(where) == 3:  # in the slot: start, length, CRC
                begin, length, crc = where
                offset = writer.write(channels[key], job.stamp_ns, slots.buffer[begin : begin + length], crc)
            else:
                offset = writer.write(channels[key], job.stamp_ns, where[0])
            if offset is not None:
                large[key] = offset
            counts[key] += 1
        slots.placement.observe(index, writer.file_position() - start, large)
        summary.frames += 1


def _no_frame(city: str, outcome: str, summary: BagSummary) -> BagError:
    """The error of a city none of whose frames converts, with the first skip reasons: a reason that names a
    parameter (a :class:`Worded`) keeps it, so the command line words it with its flag as the skip warning does."""
    reasons = [(name, reason if isinstance(reason, Worded) else Worded(reason, ())) for name, reason in summary.skipped]
    shown = first_of([f"{name}: {reason.template}" for name, reason in reasons], 3)
    parameters = tuple(dict.fromkeys(p for _, reason in reasons[:3] for p in reason.parameters))
    return BagError(f"{city}: {outcome} ({shown})", parameters=parameters)


def convert(
    root: str | Path, options: ConvertOptions, warn: Callable[[str], None] = lambda text: None, progress: bool = True
) -> list[BagSummary]:
    """Convert the Cityscapes-layout dataset at ``root``: one bag per city under ``options.out``."""
    try:
        return Converter(CityscapesDataset(root), options, warn, progress).run()
    finally:
        stop_helpers()  # nothing of the conversion runs on once it has returned
