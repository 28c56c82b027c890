"""The online validator node ``mapval_validator`` (rclpy).

Segmentation (``sensor_msgs/Image``), ``camera_info``, GPS ``fix`` and ``heading``
(``sensor_msgs/Imu``, ENU yaw) come in; the BEV and camera-view overlays
(``~/overlay``, ``~/overlay_camera``, rgb8) and ``/diagnostics`` go out. All the
numbers come from the ROS-free core (:class:`~mapval_ros.validation.validator.FrameValidator`,
:class:`~mapval_ros.runtime.pose_buffer.PoseBuffer`, :class:`~mapval_ros.runtime.tile_holder.TileHolder`,
:class:`~mapval_ros.runtime.alarms.AlarmTracker`); this module only moves messages, and
:mod:`.main` runs it as a process.

Threads: the executor runs the subscription callbacks, which only check and
store (a fix or heading goes into the pose buffer, a segmentation into a short
queue of ``frame_queue`` frames); one worker thread validates the frames. A
frame that arrives while the queue is full pushes the oldest waiting one out
(latest wins), counted in ``frames_dropped``, so the node's latency stays
bounded however fast frames come. The worker validates each frame at the pose of
its stamp (waiting, bounded, for a fix or heading still on the way) on a tile that
covers its view (cut at once, or waited for, when none in memory does); tiles are
cut ahead of need on the tile holder's own thread as fixes arrive.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, Imu, NavSatFix
from std_msgs.msg import String

from ..geo import GeoPose
from ..runtime.alarms import AlarmTracker, Level
from ..runtime.frame import Correction, FrameOutcome, FrameProcessor
from ..runtime.inputs import InputMonitor
from ..runtime.mailbox import Mailbox
from ..runtime.pose_buffer import PoseBuffer
from ..runtime.reading import stamp_seconds, take_fix, take_heading
from ..runtime.settings import NODE_NAME, Settings
from ..runtime.status import (
    INPUTS_TASK,
    VALIDATION_TASK,
    StatusBuilder,
    add_correction_values,
    add_counters,
    inputs_status,
    stale_reason,
    stale_status,
    status_name,
)
from ..runtime.step import FrameInputs, Overlays, frame_outcome, judge
from ..runtime.tile_holder import TileHolder, map_opener
from .diagnostics import ArrayWriter
from .messages import CameraImages, corrected_fix, rgb8_image
from .parameters import changed_settings, declare_settings
from .qos import input_events, subscription_qos


@dataclass
class _Arrival:
    msg: Image
    received: float
    name: str = ""  # the frame's name, when one came on ``frame_name`` just before it


class ValidatorNode(Node):
    """``mapval_validator``: see the module docstring and docs/node.md."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # diagnostic_updater names statuses after the node as it runs (a remapped name included)
        self._validation_name = status_name(self.get_name(), VALIDATION_TASK)
        self._inputs_name = status_name(self.get_name(), INPUTS_TASK)
        self.settings = declare_settings(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        s = self.settings
        self.poses = PoseBuffer(s.pose_rules())
        self.alarms = AlarmTracker(s.alarms, s.debounce)
        map_file = s["map_file"]
        self.tiles = TileHolder(
            map_opener(map_file, s["map_format"]), s["tile_radius_m"], s.tile_reach_m, s["tile_prefetch_m"]
        )
        self.processor = FrameProcessor(s)

        self._subscribe(subscription_qos(s))
        self._advertise()

        self._camera_info: CameraInfo | None = None
        self._last_frame_stamp = -math.inf
        self._last_published = time.monotonic()
        self._last_overlay = -math.inf
        self._last_validation: StatusBuilder | None = None
        self._publish_lock = threading.Lock()
        self._diagnostics = ArrayWriter()  # /diagnostics as serialised bytes: node/diagnostics.py
        self.frames_validated = 0
        self.frames_processed = 0
        #: Overlay images drawn (and published): only while someone subscribes to them.
        self.overlays_drawn = 0
        self.mailbox = Mailbox(int(s["frame_queue"]))
        self._running = True
        self._worker = threading.Thread(target=self._work, name="mapval-validate", daemon=True)
        self._worker.start()
        # A watchdog on the steady clock: with use_sim_time the node's clock stops when /clock does
        # (or never starts), and that is when STALE must be said.
        self._timer = self.create_timer(1.0, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"validating {self._sub_seg.topic_name} against {map_file or '(no map)'}; "
            f"diagnostics on /diagnostics, overlays on {self.pub_overlay.topic_name}"
        )

    def _subscribe(self, qos: QoSProfile) -> None:
        """The inputs, in the order the executor takes them when several are ready."""
        s = self.settings
        self.inputs = InputMonitor(
            {key: self.resolve_topic_name(key) for key in ("segmentation", "camera_info", "fix", "heading")}
        )
        # The executor takes ready messages in subscription order: a fix that came with its frame is
        # stored (and its tile cut started) before the frame is queued, so the frame need not wait for it.
        self._sub_fix = self.create_subscription(
            NavSatFix, "fix", self._on_fix, qos, event_callbacks=self._input_events("fix")
        )
        self._sub_heading = self.create_subscription(
            Imu, "heading", self._on_heading, qos, event_callbacks=self._input_events("heading")
        )
        self._sub_info = self.create_subscription(
            CameraInfo, "camera_info", self._on_camera_info, qos, event_callbacks=self._input_events("camera_info")
        )
        # A converted bag names each frame (std_msgs/String, no header) just before its messages; taken in this
        # order, the name is there when its frame is queued.
        self._sub_name = self.create_subscription(String, "frame_name", self._on_frame_name, qos)
        self._frame_name = ""
        self._sub_seg = self.create_subscription(
            Image, "segmentation", self._on_segmentation, qos, event_callbacks=self._input_events("segmentation")
        )
        self._camera_images = CameraImages()
        if s["camera_image"] and s["image_transport"] == "compressed":  # image_transport: <base topic>/compressed
            self.create_subscription(
                CompressedImage, f"{self.resolve_topic_name('image')}/compressed", self._on_camera_image, qos
            )
        elif s["camera_image"]:
            self.create_subscription(Image, "image", self._on_camera_image, qos)

    def _advertise(self) -> None:
        """The overlays, the corrected fix and /diagnostics."""
        self.pub_overlay = self.create_publisher(Image, "~/overlay", 2)
        self.pub_camera_overlay = self.create_publisher(Image, "~/overlay_camera", 2)
        self.pub_corrected_fix = self.create_publisher(NavSatFix, "~/corrected_fix", 10)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)

    # -- parameters -------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        result, settings = changed_settings(self.settings, params)
        if settings is None:
            return result
        self.settings = settings
        self.poses.rules = settings.pose_rules()
        self.alarms.configure(settings.alarms, settings.debounce)
        self.processor.configure(settings)
        return result

    def _input_events(self, key: str) -> SubscriptionEventCallbacks:
        return input_events(self.inputs, key, self.settings["qos.reliability"], self.get_logger().warning)

    # -- callbacks: check and store, never process ------------------------------------------------
    def _on_segmentation(self, msg: Image) -> None:
        name, self._frame_name = self._frame_name, ""  # a name serves one frame
        self.mailbox.put(_Arrival(msg, self.inputs.arrived("segmentation"), name))

    def _on_frame_name(self, msg: String) -> None:
        self._frame_name = msg.data

    def _on_camera_image(self, msg: Image | CompressedImage) -> None:
        self._camera_images.keep(msg)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        self.inputs.arrived("camera_info")
        self._camera_info = msg

    def _on_fix(self, msg: NavSatFix) -> None:
        if take_fix(msg, self.inputs, self.poses):
            self.tiles.prefetch(msg.latitude, msg.longitude)  # the frame of this fix usually comes after it

    def _on_heading(self, msg: Imu) -> None:
        take_heading(msg, self.inputs, self.poses)

    # -- the worker ---------------------------------------------------------------------------------
    def _work(self) -> None:
        while self._running:
            arrival = self.mailbox.take(timeout=0.5)
            if arrival is None:
                continue
            try:
                self._process(arrival)
            except Exception as exc:  # noqa: BLE001 - the node must outlive any one frame; say what happened
                self.get_logger().error(f"frame processing failed: {type(exc).__name__}: {exc}")
                status = StatusBuilder(self._validation_name, arrival.msg.header.frame_id)
                status.summary(Level.ERROR, f"internal error: {type(exc).__name__}: {exc}")
                self._publish(arrival.msg.header.stamp, status)

    def _process(self, arrival: _Arrival) -> None:
        msg = arrival.msg
        start = time.perf_counter()
        self.frames_processed += 1
        stamp = stamp_seconds(msg.header.stamp)
        if stamp < self._last_frame_stamp:
            self.alarms.reset()
        self._last_frame_stamp = stamp
        settings = self.settings
        status = StatusBuilder(self._validation_name, msg.header.frame_id)
        if arrival.name:
            status.add("frame_name", arrival.name)
        outcome = self._validate(msg, settings, status)
        processing_ms = 1e3 * (time.perf_counter() - start)
        if outcome is not None:
            self.frames_validated += 1
            report = judge(outcome, self.alarms, status, processing_ms)
            for alarm in report.raised_now:
                self.get_logger().warning(f"alarm raised: {alarm.message}")
            self._publish_overlays(msg, outcome)
            status.add("overlays_drawn", self.overlays_drawn)
            if outcome.correction is not None:
                add_correction_values(status, outcome.correction.tracker, outcome.correction.search)
                self._publish_correction(msg, outcome.pose, outcome.correction)
        else:
            status.add("processing_ms", processing_ms)
        add_counters(
            status,
            self.frames_processed,
            self.frames_validated,
            self.mailbox.dropped,
            self.poses,
            self.tiles,
            outcome,
            1e3 * (time.monotonic() - arrival.received),
        )
        self._publish(msg.header.stamp, status)

    def _validate(self, msg: Image, settings: Settings, status: StatusBuilder) -> FrameOutcome | None:
        """The outcome of one frame, or None after putting the reason into ``status``."""
        given = FrameInputs(
            settings, self.processor, self.poses, self.tiles, self.inputs, self._camera_info, self._sub_info.topic_name
        )
        return frame_outcome(
            msg, stamp_seconds(msg.header.stamp), given, status, lambda _size: self._overlays(msg, status)
        )

    def _overlays(self, msg: Image, status: StatusBuilder) -> Overlays:
        """The overlays to draw for a frame: those subscribed to, at most ``overlay_max_hz`` frames a second."""
        settings = self.settings
        max_hz = settings["overlay_max_hz"]
        overlay_due = max_hz == 0 or time.monotonic() - self._last_overlay >= 1.0 / max_hz
        want_overlay = overlay_due and settings["publish_overlay"] and self.pub_overlay.get_subscription_count() > 0
        want_camera = (
            overlay_due and settings["publish_camera_overlay"] and self.pub_camera_overlay.get_subscription_count() > 0
        )
        if want_overlay or want_camera:
            self._last_overlay = time.monotonic()
        rgb = self._camera_rgb(msg, status) if want_camera else None
        return Overlays(want_overlay, want_camera, rgb)

    def _camera_rgb(self, msg: Image, status: StatusBuilder) -> np.ndarray | None:
        """The camera image with the frame's stamp as RGB at the mask's size, or None (overlay on label colours)."""
        if not self.settings["camera_image"]:
            return None
        rgb, why_not = self._camera_images.rgb_for(msg)
        if rgb is None:
            status.add("camera_image", why_not)
        return rgb

    # -- publishing -------------------------------------------------------------------------------
    def _publish_overlays(self, msg: Image, outcome: FrameOutcome) -> None:
        for image, publisher in (
            (outcome.overlay, self.pub_overlay),
            (outcome.camera_overlay, self.pub_camera_overlay),
        ):
            if image is not None:
                publisher.publish(rgb8_image(msg.header, image))
                self.overlays_drawn += 1

    def _publish_correction(self, msg: Image, pose: GeoPose, correction: Correction) -> None:
        """``correction: self``: the tracked pose on ``~/corrected_fix`` once the tracker has learnt an offset."""
        if correction.tracker.initialised:  # before, the tracked pose is the fix itself
            self.pub_corrected_fix.publish(corrected_fix(msg.header.stamp, pose, correction.tracker.covariance))

    def _inputs_status(self, settings: Settings, frame_id: str) -> StatusBuilder:
        return inputs_status(
            self._inputs_name,
            frame_id,
            self.inputs,
            settings["stale_timeout_s"],
            self.poses,
            self.tiles,
            settings["map_file"],
        )

    def _publish(self, stamp: Time, validation: StatusBuilder) -> None:
        inputs = self._inputs_status(self.settings, validation.hardware_id)
        with self._publish_lock:
            self.pub_diagnostics.publish(self._diagnostics.array(stamp, [validation, inputs]))
            self._last_published = time.monotonic()
            self._last_validation = validation

    def _on_timer(self) -> None:
        """While no frames come, republish the statuses as STALE once a second, with the reason."""
        timeout = self.settings["stale_timeout_s"]
        idle = time.monotonic() - self._last_published
        if idle < min(timeout, 1.0) - 0.05:
            return
        seg_age = self.inputs.inputs["segmentation"].age_s(time.monotonic())
        reason = stale_reason(seg_age, timeout, self._sub_seg.topic_name, self.tiles.map_error)
        if reason is None:
            return
        status = stale_status(self._validation_name, self._last_validation, reason, self.mailbox.dropped)
        inputs = self._inputs_status(self.settings, status.hardware_id)
        now = self.get_clock().now().to_msg()
        with self._publish_lock:
            self.pub_diagnostics.publish(self._diagnostics.array(now, [status, inputs]))
            self._last_published = time.monotonic()

    def destroy_node(self) -> None:
        self._running = False
        self.mailbox.close()
        self._worker.join(timeout=5.0)
        self.tiles.close()
        super().destroy_node()
