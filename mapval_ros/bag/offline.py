"""A recorded bag through the node's runtime, offline: every frame's status, metrics and alarms, as fast as it reads.

The node's per-frame code (:mod:`mapval_ros.runtime.step`: the same labels, camera,
pose pairing by stamp, tile holder, metrics and alarms) runs on the bag's messages in
log-time order, each input handled as the node's callbacks handle it. Only the
waiting differs: the node waits, up to ``pose_wait_s`` of wall time, for a fix or
heading after a frame's stamp that is still on its way; here a frame waits in bag
time instead, until both streams have a sample at or after its stamp or the bag is
``pose_wait_s`` past the frame's arrival (what came later would have come too late for
the node too), so a bag is validated as the node would have validated it had it kept up,
at the speed the machine reads and validates. Tiles are cut as the node's loader
cuts them (each fix's prefetch finished before the next message), so the frames get
the node's tiles.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import cv2

from ..errors import MapvalError
from ..geo import GeoPose
from ..map.tile_cache import TileSource
from ..runtime.alarms import AlarmTracker, Level
from ..runtime.frame import FrameOutcome, FrameProcessor
from ..runtime.inputs import InputMonitor
from ..runtime.pose_buffer import PoseBuffer
from ..runtime.reading import camera_rgb, stamp_seconds, take_fix, take_heading
from ..runtime.settings import NODE_NAME, Settings
from ..runtime.status import VALIDATION_TASK, StatusBuilder, status_name
from ..runtime.step import FrameInputs, Overlays, frame_outcome, judge
from ..runtime.tile_holder import TileHolder
from ..validation.metrics import Metrics
from .options import COMPRESSED_SUFFIX, BagError, TopicNames
from .read_ahead import read_ahead
from .recording import CameraInfoView, Recording, camera_info_of

#: The inputs ``validate --bag`` reads: the node's four, the camera image (for ``--overlays``) and the frame names
#: ``mapval convert`` writes; by default on the converter's topics.
DEFAULT_TOPICS = {
    "segmentation": TopicNames.prediction,
    "camera_info": TopicNames.camera_info,
    "fix": TopicNames.fix,
    "heading": TopicNames.heading,
    "image": TopicNames.image,
    "frame_name": TopicNames.frame_name,
}
#: How many camera images are kept for frames still to come (the node keeps as many).
_IMAGES_KEPT = 8


def bag_topics(overrides: dict[str, str]) -> dict[str, str]:
    """The topic of each input, ``overrides`` (``--topic KEY=NAME``) over the defaults; BagError for a bad key."""
    unknown = sorted(set(overrides) - set(DEFAULT_TOPICS))
    if unknown:
        raise BagError(f"unknown topic key {', '.join(unknown)} (keys: {', '.join(DEFAULT_TOPICS)})")
    return {**DEFAULT_TOPICS, **overrides}


@dataclass(frozen=True)
class FrameRow:
    """One segmentation frame of a bag as the node would have reported it."""

    bag: str
    index: int  # the frame's place among the bag's segmentation messages
    stamp_ns: int
    name: str  # the frame's name (a converted bag's Cityscapes frame), "" when the bag names none
    level: Level  # the node's road-validation status: level and message
    message: str
    pose: GeoPose | None  # the pose validated at; None when the frame was not validated (``message`` says why)
    metrics: Metrics | None
    alarm_level: Level
    raised: tuple[str, ...]  # alarms raised at this frame ("false-positive road WARN")
    cleared: tuple[str, ...]

    @property
    def stamp(self) -> str:
        """``sec.nanosec``, as the node's diagnostics and ``mapval demo`` write stamps."""
        return f"{self.stamp_ns // 1_000_000_000}.{self.stamp_ns % 1_000_000_000:09d}"


@dataclass
class _Waiting:
    msg: Any
    stamp: float
    stamp_ns: int
    log_ns: int
    info: CameraInfoView | None
    index: int


class BagRun:
    """The node's runtime for one bag: pose buffer, tile holder, frame processor and alarms, fed message by message."""

    def __init__(
        self,
        recording: Recording,
        settings: Settings,
        open_source: Callable[[], TileSource],
        topics: dict[str, str],
        overlays: Path | None = None,
    ) -> None:
        self.recording = recording
        self.topics = topics
        self.wait_ns = int(settings["pose_wait_s"] * 1e9)
        # Waiting is done in bag time (see the module docstring), so the shared code never blocks.
        self.settings = Settings(dict(settings.values, pose_wait_s=0.0), settings.alarms, settings.debounce)
        self.poses = PoseBuffer(settings.pose_rules())
        self.alarms = AlarmTracker(settings.alarms, settings.debounce)
        self.tiles = TileHolder(
            open_source, settings["tile_radius_m"], settings.tile_reach_m, settings["tile_prefetch_m"]
        )
        self.processor = FrameProcessor(settings)
        self.inputs = InputMonitor({key: topics[key] for key in ("segmentation", "camera_info", "fix", "heading")})
        self.overlays = overlays
        self.status_name = status_name(NODE_NAME, VALIDATION_TASK)
        self._info: CameraInfoView | None = None
        self._names: dict[int, str] = {}
        self._images: dict[int, Any] = {}
        self._waiting: deque[_Waiting] = deque()
        self._last_stamp = float("-inf")
        self.received = 0  # segmentation frames so far

    def _image_topics(self) -> dict[str, str]:
        image = self.topics["image"]
        return {image: "image", image + COMPRESSED_SUFFIX: "image"} if self.overlays is not None else {}

    def frames(self) -> Iterator[Callable[[], FrameRow]]:
        """Each segmentation frame, in the order the node would have processed them, as the call that validates it
        and gives its row; call each before asking for the next (the frames after it are read meanwhile). So a
        caller that stops between frames (the frame loop) keeps the frame it validated last."""
        by_topic = {topic: key for key, topic in self.topics.items() if key != "image"} | self._image_topics()
        if self.topics["segmentation"] not in self.recording.topics:
            images = sorted(t for t, m in self.recording.topics.items() if m.endswith(("/Image", "/CompressedImage")))
            raise BagError(
                f"{self.recording.path}: no topic {self.topics['segmentation']} (its image topics: "
                f"{', '.join(images) or 'none'}); choose one with {{topic}} segmentation=NAME",
                parameters=("topic",),
            )
        try:
            messages = read_ahead(self.recording.messages(set(by_topic)), self.topics["segmentation"])
            for topic, log_ns, msg in messages:
                self._take(by_topic[topic], log_ns, msg)
                while self._waiting and self._ready(self._waiting[0], log_ns):
                    yield partial(self._process, self._waiting.popleft())
            while self._waiting:
                yield partial(self._process, self._waiting.popleft())
        finally:
            self.tiles.close()

    def _take(self, key: str, log_ns: int, msg: Any) -> None:
        """One message, handled as the node's subscription callback handles it."""
        if key == "segmentation":
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.inputs.arrived(key)
            self._waiting.append(
                _Waiting(msg, stamp_seconds(msg.header.stamp), stamp_ns, log_ns, self._info, self.received)
            )
            self.received += 1
        elif key == "camera_info":
            self.inputs.arrived(key)
            self._info = camera_info_of(msg)
        elif key == "fix":
            self._fix(msg)
        elif key == "heading":
            take_heading(msg, self.inputs, self.poses)
        elif key == "frame_name":
            self._names[log_ns] = str(msg.data)
        elif key == "image":
            self._images[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg
            while len(self._images) > _IMAGES_KEPT:
                self._images.pop(next(iter(self._images)))

    def _fix(self, msg: Any) -> None:
        if not take_fix(msg, self.inputs, self.poses):
            return
        self.tiles.prefetch(msg.latitude, msg.longitude)
        self.tiles.wait_idle(self.settings["tile_wait_s"] + 60.0)  # the loader keeps up, as it does online

    def _ready(self, frame: _Waiting, log_ns: int) -> bool:
        """Whether the node would process the frame now: its pose samples are in, or it would wait no longer."""
        return log_ns - frame.log_ns > self.wait_ns or not self.poses.match(frame.stamp).waiting_for

    def _process(self, frame: _Waiting) -> FrameRow:
        start = time.perf_counter()
        if frame.stamp < self._last_stamp:
            self.alarms.reset()
        self._last_stamp = frame.stamp
        status = StatusBuilder(self.status_name, frame.msg.header.frame_id)
        given = FrameInputs(
            self.settings, self.processor, self.poses, self.tiles, self.inputs, frame.info, self.topics["camera_info"]
        )
        before = self.alarms.raised()
        outcome = frame_outcome(frame.msg, frame.stamp, given, status, lambda size: self._overlays(frame, size))
        if outcome is not None:
            judge(outcome, self.alarms, status, 1e3 * (time.perf_counter() - start))
        after = self.alarms.raised()
        name = self._names.get(frame.stamp_ns) or self._names.get(frame.log_ns, "")
        row = FrameRow(
            self.recording.name,
            frame.index,
            frame.stamp_ns,
            name,
            status.level,
            status.message,
            outcome.pose if outcome is not None else None,
            outcome.scores if outcome is not None else None,
            self.alarms.report().level,
            self._alarm_names(after - before),
            self._alarm_names(before - after),
        )
        if outcome is not None and self.overlays is not None:
            self._write_overlays(row, outcome)
        return row

    def _alarm_names(self, alarms: frozenset[tuple[str, Level]]) -> tuple[str, ...]:
        """``"false-positive road WARN"`` for each alarm, in the order the node's status message lists them."""
        return tuple(
            f"{alarm.meaning} {level.name}"
            for alarm in self.alarms.alarms
            for level in (Level.WARN, Level.ERROR)
            if (alarm.metric, level) in alarms
        )

    def _overlays(self, frame: _Waiting, size: tuple[int, int]) -> Overlays:
        if self.overlays is None:
            return Overlays()
        image = self._images.get(frame.stamp_ns)
        rgb = None
        if image is not None:
            try:
                rgb = camera_rgb(image, *size)
            except MapvalError:
                rgb = None  # drawn over the label colours, as the node does
        return Overlays(True, True, rgb)

    def _write_overlays(self, row: FrameRow, outcome: FrameOutcome) -> None:
        assert self.overlays is not None
        stem = row.name or f"{row.bag}_{row.index:06d}"
        for suffix, image in (("bev", outcome.overlay), ("camera", outcome.camera_overlay)):
            path = self.overlays / f"{stem}_{suffix}.png"
            if image is not None and not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
                raise BagError(f"cannot write overlay {path}")
