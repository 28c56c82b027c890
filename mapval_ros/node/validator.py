"""The online validator node ``mapval_validator`` (rclpy).

Segmentation (``sensor_msgs/Image``), ``camera_info``, GPS ``fix`` and ``heading``
(``sensor_msgs/Imu``, ENU yaw) come in; the BEV and camera-view overlays
(``~/overlay``, ``~/overlay_camera``, rgb8) and ``/diagnostics`` go out. All the
numbers come from the ROS-free core (:class:`~mapval_ros.validation.validator.FrameValidator`,
:class:`~mapval_ros.runtime.pose_buffer.PoseBuffer`, :class:`~mapval_ros.runtime.tile_holder.TileHolder`,
:class:`~mapval_ros.runtime.alarms.AlarmTracker`); this module only moves messages.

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

import argparse
import array
import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_policy_name_from_kind
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, Imu, NavSatFix, NavSatStatus

from ..runtime.alarms import AlarmTracker, Level
from ..runtime.compressed_image import compressed_to_rgb
from ..errors import ConfigError, MapError, MapvalError
from ..geo import quaternion_to_yaw
from ..validation.labels import decode_labels
from ..map import RoadSource, open_map
from ..validation.metrics import metrics_text
from ..runtime.pose_buffer import PoseBuffer
from ..runtime.rosimage import ENCODINGS, image_to_array, to_rgb
from ..runtime.tile_holder import TileHolder, TileState
from .diagnostics import StatusBuilder, make_array
from ..runtime.frame import FrameOutcome, FrameProcessor
from ..runtime.inputs import InputMonitor
from ..runtime.settings import NODE_NAME, SPECS, Settings, check_value, defaults, unknown_parameter
from .teardown import shut_down, spin
from .transport import use_shipped_profile
from .usage import DESCRIPTION, usage_epilog

#: Image encodings each label encoding accepts (mono labels as 8-bit, colour in either channel order).
_ACCEPTED = {"labelIds": ("mono8", "8UC1"), "trainIds": ("mono8", "8UC1"), "color": ("rgb8", "bgr8", "8UC3")}
_FIX_STATUS = {NavSatStatus.STATUS_NO_FIX: "NO_FIX"}
#: Camera images kept for stamp matching: the frame usually comes a few tens of milliseconds after its image.
_CAMERA_IMAGES_KEPT = 8


def stamp_seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class Mailbox:
    """A bounded frame queue: ``put`` drops the oldest waiting frame when full (counted), ``take`` waits for one.

    Capacity 1 is pure latest-wins; more rides out slow frames (one waiting for its fix, a GC pause,
    a busy core) without a drop, at the price of that many frames of extra latency while it catches up.
    """

    def __init__(self, capacity: int) -> None:
        self._cond = threading.Condition()
        self._items: deque = deque()
        self.capacity = capacity
        self._closed = False
        self.dropped = 0

    def put(self, item: Any) -> None:
        with self._cond:
            while len(self._items) >= self.capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cond.notify()

    def take(self, timeout: float) -> Any:
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout)
            return self._items.popleft() if self._items else None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


@dataclass
class _Arrival:
    msg: Image
    received: float


def _descriptor(name: str) -> ParameterDescriptor:
    spec = next(s for s in SPECS if s.name == name)
    extra = f" (one of: {', '.join(spec.choices)})" if spec.choices else ""
    desc = ParameterDescriptor(description=spec.description + extra, read_only=not spec.runtime)
    if spec.low is not None:
        if isinstance(spec.low, int) and isinstance(spec.high, int):
            desc.integer_range = [IntegerRange(from_value=spec.low, to_value=spec.high, step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    return desc


class ValidatorNode(Node):
    """``mapval_validator``: see the module docstring and the README section on the node."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # diagnostic_updater names statuses after the node as it runs (a remapped name included)
        self._validation_name = f"{self.get_name()}: road validation"
        self._inputs_name = f"{self.get_name()}: inputs"
        for name, value in defaults().items():
            self.declare_parameter(name, value, _descriptor(name))
        # rclpy keeps the parameters of --params-file and -p in _parameter_overrides (there is no public getter);
        # one the node never declared would otherwise be dropped without a word.
        for name in self._parameter_overrides:
            if not self.has_parameter(name):
                raise ConfigError(unknown_parameter(name, self.list_parameters([], 0).names))
        self.settings = Settings.from_values({p.name: p.value for p in self.get_parameters([s.name for s in SPECS])})
        self.add_on_set_parameters_callback(self._on_set_parameters)

        s = self.settings
        self.poses = PoseBuffer(s.pose_rules())
        self.alarms = AlarmTracker(s.alarms, s.debounce)
        map_file = s["map_file"]
        self.tiles = TileHolder(_map_opener(map_file, s["map_format"]), s["tile_radius_m"], s.view_radius_m,
                                s["tile_prefetch_m"])
        self.processor = FrameProcessor(s)

        qos = QoSProfile(depth=int(s["qos.depth"]), history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if s["qos.reliability"] == "reliable"
                         else ReliabilityPolicy.BEST_EFFORT)
        self.inputs = InputMonitor({key: self.resolve_topic_name(key) for key in
                                    ("segmentation", "camera_info", "fix", "heading")})
        # The executor takes ready messages in subscription order: a fix that came with its frame is
        # stored (and its tile cut started) before the frame is queued, so the frame need not wait for it.
        self._sub_fix = self.create_subscription(NavSatFix, "fix", self._on_fix, qos,
                                                 event_callbacks=self._qos_events("fix"))
        self._sub_heading = self.create_subscription(Imu, "heading", self._on_heading, qos,
                                                     event_callbacks=self._qos_events("heading"))
        self._sub_info = self.create_subscription(CameraInfo, "camera_info", self._on_camera_info, qos,
                                                  event_callbacks=self._qos_events("camera_info"))
        self._sub_seg = self.create_subscription(Image, "segmentation", self._on_segmentation, qos,
                                                 event_callbacks=self._qos_events("segmentation"))
        self._camera_images: dict[tuple[int, int], Image | CompressedImage] = {}
        if s["camera_image"] and s["image_transport"] == "compressed":  # image_transport: <base topic>/compressed
            self.create_subscription(CompressedImage, f"{self.resolve_topic_name('image')}/compressed",
                                     self._on_camera_image, qos)
        elif s["camera_image"]:
            self.create_subscription(Image, "image", self._on_camera_image, qos)
        self.pub_overlay = self.create_publisher(Image, "~/overlay", 2)
        self.pub_camera_overlay = self.create_publisher(Image, "~/overlay_camera", 2)
        self.pub_corrected_fix = self.create_publisher(NavSatFix, "~/corrected_fix", 10)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)

        self._camera_info: CameraInfo | None = None
        self._last_frame_stamp = -math.inf
        self._last_published = time.monotonic()
        self._last_overlay = -math.inf
        self._last_validation: StatusBuilder | None = None
        self._publish_lock = threading.Lock()
        self.frames_validated = 0
        self.frames_processed = 0
        self.mailbox = Mailbox(int(s["frame_queue"]))
        self._running = True
        self._worker = threading.Thread(target=self._work, name="mapval-validate", daemon=True)
        self._worker.start()
        # A watchdog on the steady clock: with use_sim_time the node's clock stops when /clock does
        # (or never starts), and that is when STALE must be said.
        self._timer = self.create_timer(1.0, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"validating {self._sub_seg.topic_name} against {map_file or '(no map)'}; "
            f"diagnostics on /diagnostics, overlays on {self.pub_overlay.topic_name}")

    # -- parameters -------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = dict(self.settings.values)
        for p in params:
            reason = check_value(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            values[p.name] = p.value
        try:
            settings = Settings.from_values(values)
        except MapvalError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.settings = settings
        self.poses.rules = settings.pose_rules()
        self.alarms.configure(settings.alarms, settings.debounce)
        self.processor.configure(settings)
        return SetParametersResult(successful=True)

    def _qos_events(self, key: str) -> SubscriptionEventCallbacks:
        """Say so when a publisher cannot connect (e.g. best-effort against our reliable) or messages are lost."""
        reliability = self.settings["qos.reliability"]

        def incompatible(info) -> None:
            policy = qos_policy_name_from_kind(info.last_policy_kind)
            reason = (f"a publisher's QoS is incompatible ({policy}); this subscription is {reliability}"
                      + ("; set qos.reliability:=best_effort to accept best-effort publishers"
                         if policy == "RELIABILITY" else ""))
            self.inputs.reject(key, reason)
            self.get_logger().warning(f"{self.inputs.inputs[key].topic}: {reason}")

        def lost(info) -> None:
            self.inputs.lost(key, info.total_count_change)

        return SubscriptionEventCallbacks(incompatible_qos=incompatible, message_lost=lost)

    # -- callbacks: check and store, never process ------------------------------------------------
    def _on_segmentation(self, msg: Image) -> None:
        self.mailbox.put(_Arrival(msg, self.inputs.arrived("segmentation")))

    def _on_camera_image(self, msg: Image | CompressedImage) -> None:
        """Keep the last few camera images by stamp; the frame with the same stamp draws its overlay on one."""
        images = self._camera_images
        images[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = msg
        while len(images) > _CAMERA_IMAGES_KEPT:
            images.pop(next(iter(images)))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        self.inputs.arrived("camera_info")
        self._camera_info = msg

    def _on_fix(self, msg: NavSatFix) -> None:
        self.inputs.arrived("fix")
        reason = fix_problem(msg)
        if reason:
            self.inputs.reject("fix", reason)
            return
        self.poses.add_fix(stamp_seconds(msg.header.stamp), msg.latitude, msg.longitude)
        self.tiles.prefetch(msg.latitude, msg.longitude)  # the frame of this fix usually comes after it

    def _on_heading(self, msg: Imu) -> None:
        self.inputs.arrived("heading")
        try:
            yaw = heading_yaw(msg)
        except ValueError as exc:
            self.inputs.reject("heading", str(exc))
            return
        self.poses.add_heading(stamp_seconds(msg.header.stamp), yaw)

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
        outcome = self._validate(msg, settings, status)
        processing_ms = 1e3 * (time.perf_counter() - start)
        if outcome is not None:
            self.frames_validated += 1
            report = self.alarms.update(outcome.metrics)
            for alarm in report.raised_now:
                self.get_logger().warning(f"alarm raised: {alarm.message}")
            if report.level != Level.OK:
                status.summary(report.level, report.message)
            else:
                m = outcome.metrics
                status.summary(Level.OK, metrics_text(m["ios"], m["iom"], m["dice"]))
            if outcome.note:
                status.merge_summary(Level.OK, outcome.note)
            for key in ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2", "visible_area_m2"):
                status.add(key, float(outcome.metrics[key]))
            status.add("pose_age_s", outcome.pose_age_s)
            status.add("processing_ms", processing_ms)
            status.add("validate_ms", outcome.validate_ms)
            # Degrees to 1e-8 (about 1 mm): diagnostic_updater's 6 significant digits would be 11 m.
            status.add("latitude", f"{outcome.pose.lat:.8f}")
            status.add("longitude", f"{outcome.pose.lon:.8f}")
            status.add("yaw_rad", outcome.pose.yaw)
            status.add("pose_interpolated", outcome.interpolated)
            status.add("alarm_level", report.level.name)
            status.add("alarms_raised", self.alarms.raised_count)
            self._publish_overlays(msg, outcome, settings)
            if outcome.correction is not None:
                self._publish_correction(msg, outcome, status)
        else:
            status.add("processing_ms", processing_ms)
        status.add("frames_processed", self.frames_processed)
        status.add("frames_validated", self.frames_validated)
        status.add("frames_dropped", self.mailbox.dropped)
        status.add("pose_waits", self.poses.waits)
        status.add("pose_wait_total_s", self.poses.wait_seconds)
        status.add("tile_loads", self.tiles.loads)
        status.add("tile_waits", self.tiles.waits)
        status.add("tile_wait_total_s", self.tiles.wait_seconds)
        tile = outcome.tile if outcome is not None else self.tiles.tile
        if tile is not None:  # the tile this frame was validated on (a newer one may have arrived since)
            status.add("tile_center", f"{tile.center_lat!r},{tile.center_lon!r}")
        status.add("latency_ms", 1e3 * (time.monotonic() - arrival.received))
        self._publish(msg.header.stamp, status)

    def _validate(self, msg: Image, settings: Settings, status: StatusBuilder) -> FrameOutcome | None:
        """The outcome of one frame, or None after putting the reason into ``status``."""
        encoding = settings["label_encoding"]
        try:
            if msg.encoding not in _ACCEPTED[encoding]:
                raise MapvalError(f"image encoding {msg.encoding!r} does not carry label_encoding {encoding!r} "
                                  f"(expected {' or '.join(_ACCEPTED[encoding])})")
            pixels = image_to_array(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)
            labels = decode_labels(pixels, "color_bgr" if msg.encoding == "bgr8" else encoding)
        except MapvalError as exc:
            self.inputs.reject("segmentation", str(exc))
            status.summary(Level.ERROR, f"segmentation rejected: {exc}")
            return None
        if self.tiles.map_error:  # nothing can be validated; say that first, whatever else is missing
            status.summary(Level.ERROR, f"no map: {self.tiles.map_error}")
            return None
        info = self._camera_info
        if info is None:
            status.summary(Level.WARN, f"no camera_info received on {self._sub_info.topic_name}")
            return None
        try:
            camera = self.processor.camera_for(info, settings, (msg.width, msg.height))
        except MapvalError as exc:
            self.inputs.reject("camera_info", str(exc))
            status.summary(Level.ERROR, f"camera_info unusable: {exc}")
            return None
        stamp = stamp_seconds(msg.header.stamp)
        match = self.poses.match(stamp)
        if match.waiting_for and settings["pose_wait_s"] > 0:  # the frame overtook its fix or heading
            waited = self.poses.wait_for(stamp, settings["pose_wait_s"], settings["stale_timeout_s"])
            if waited > 0:
                status.add("pose_wait_ms", 1e3 * waited)
            match = self.poses.match(stamp)  # samples may have come meanwhile, waited for or not
        if match.pose is None:
            reasons = [match.reason]
            for key in match.missing:
                error = self.inputs.last_error(key)
                if error:
                    reasons.append(f"last {key} rejected: {error}")
            status.summary(Level.WARN, "no pose for the frame: " + "; ".join(reasons))
            if math.isfinite(match.age_s):
                status.add("pose_age_s", match.age_s)
            return None
        found = self.tiles.tile_for(match.pose.lat, match.pose.lon, settings["tile_wait_s"])
        if found.wait_s > 0:
            status.add("tile_wait_ms", 1e3 * found.wait_s)
        if found.state != TileState.READY:
            status.summary(Level.ERROR if found.state == TileState.NO_MAP else Level.WARN, found.reason)
            return None
        max_hz = settings["overlay_max_hz"]
        overlay_due = max_hz == 0 or time.monotonic() - self._last_overlay >= 1.0 / max_hz
        want_overlay = overlay_due and settings["publish_overlay"] and self.pub_overlay.get_subscription_count() > 0
        want_camera = (overlay_due and settings["publish_camera_overlay"]
                       and self.pub_camera_overlay.get_subscription_count() > 0)
        if want_overlay or want_camera:
            self._last_overlay = time.monotonic()
        rgb = self._camera_rgb(msg, status) if want_camera else None
        try:
            return self.processor.validate(camera, labels, found.tile, match, want_overlay, want_camera, rgb,
                                           stamp=stamp_seconds(msg.header.stamp))
        except MapvalError as exc:
            status.summary(Level.ERROR, f"validation failed: {exc}")
            return None

    def _camera_rgb(self, msg: Image, status: StatusBuilder) -> np.ndarray | None:
        """The camera image with the frame's stamp as RGB at the mask's size, or None (overlay on label colours)."""
        if not self.settings["camera_image"]:
            return None
        image = self._camera_images.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if image is None:
            status.add("camera_image", "none with the frame's stamp")
            return None
        try:
            if isinstance(image, CompressedImage):
                rgb = compressed_to_rgb(image.format, image.data)
            else:
                rgb = to_rgb(image_to_array(image.height, image.width, image.encoding, image.is_bigendian,
                                            image.step, image.data), image.encoding)
        except MapvalError as exc:
            status.add("camera_image", f"rejected: {exc}")
            return None
        if rgb.shape[:2] != (msg.height, msg.width):
            rgb = cv2.resize(rgb, (msg.width, msg.height), interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(rgb)

    # -- publishing -------------------------------------------------------------------------------
    def _publish_overlays(self, msg: Image, outcome: FrameOutcome, settings: Settings) -> None:
        for image, publisher in ((outcome.overlay, self.pub_overlay), (outcome.camera_overlay, self.pub_camera_overlay)):
            if image is None:
                continue
            out = Image()
            out.header = msg.header
            out.height, out.width = int(image.shape[0]), int(image.shape[1])
            out.encoding = "rgb8"
            out.is_bigendian = 0
            out.step = out.width * ENCODINGS["rgb8"].pixel_bytes
            data = array.array("B")
            data.frombytes(memoryview(image.reshape(-1)))  # one memcpy; assigning bytes would go element-wise
            out.data = data
            publisher.publish(out)

    def _publish_correction(self, msg: Image, outcome: FrameOutcome, status: StatusBuilder) -> None:
        """``correction: self``: the tracker's state on the diagnostics, the tracked pose on ``~/corrected_fix``."""
        tracker, result = outcome.tracker, outcome.correction
        status.add("correction_accepted", tracker.accepted)
        status.add("correction_rejected", tracker.rejected)
        status.add("correction_last", tracker.last_reason)
        status.add("correction_offset_east_m", float(tracker.offset[0]))
        status.add("correction_offset_north_m", float(tracker.offset[1]))
        status.add("correction_offset_yaw_rad", tracker.yaw_offset)
        status.add("correction_ms", 1e3 * result.time_s)
        if not tracker.initialised:
            return  # nothing learnt yet: the tracked pose is the fix itself
        fix = NavSatFix()
        fix.header.stamp = msg.header.stamp
        fix.header.frame_id = "base_link"  # the corrected position is the vehicle origin, not the antenna
        fix.status.status = NavSatStatus.STATUS_FIX
        fix.latitude, fix.longitude, fix.altitude = outcome.pose.lat, outcome.pose.lon, math.nan
        cov = tracker.covariance
        fix.position_covariance = [float(cov[0, 0]), float(cov[0, 1]), 0.0, float(cov[1, 0]), float(cov[1, 1]), 0.0,
                                   0.0, 0.0, 0.0]
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_APPROXIMATED
        self.pub_corrected_fix.publish(fix)

    def _inputs_status(self, settings: Settings, frame_id: str) -> StatusBuilder:
        status = StatusBuilder(self._inputs_name, frame_id)
        stale = self.inputs.stale(settings["stale_timeout_s"])
        if stale:
            status.summary(Level.STALE, "; ".join(stale))
        else:
            status.summary(Level.OK, "all inputs arriving")
        for key, value in self.inputs.values():
            status.add(key, value)
        status.add("pose_resets", self.poses.resets)
        status.add("pose_jumps", self.poses.jumps)
        status.add("map_file", settings["map_file"])
        if self.tiles.map_error:
            status.merge_summary(Level.ERROR, f"no map: {self.tiles.map_error}")
        return status

    def _publish(self, stamp, validation: StatusBuilder) -> None:
        inputs = self._inputs_status(self.settings, validation.hardware_id)
        with self._publish_lock:
            self.pub_diagnostics.publish(make_array(stamp, [validation, inputs]))
            self._last_published = time.monotonic()
            self._last_validation = validation

    def _on_timer(self) -> None:
        """While no frames come, republish the statuses as STALE once a second, with the reason."""
        timeout = self.settings["stale_timeout_s"]
        idle = time.monotonic() - self._last_published
        if idle < min(timeout, 1.0) - 0.05:
            return
        last = self._last_validation
        seg_age = self.inputs.inputs["segmentation"].age_s(time.monotonic())
        if not math.isinf(seg_age) and seg_age < timeout:
            return  # frames are arriving; the worker publishes for each one
        status = StatusBuilder(self._validation_name, last.hardware_id if last else "")
        reason = (f"no segmentation received on {self._sub_seg.topic_name}" if math.isinf(seg_age)
                  else f"no segmentation for {seg_age:.1f} s on {self._sub_seg.topic_name}")
        if self.tiles.map_error:
            reason += f"; no map: {self.tiles.map_error}"
        status.summary(Level.STALE, reason)
        if last is not None:
            status.values = [kv for kv in last.values if kv[0] != "frames_dropped"]
        status.add("frames_dropped", self.mailbox.dropped)
        inputs = self._inputs_status(self.settings, status.hardware_id)
        with self._publish_lock:
            self.pub_diagnostics.publish(make_array(self.get_clock().now().to_msg(), [status, inputs]))
            self._last_published = time.monotonic()

    def destroy_node(self) -> None:
        self._running = False
        self.mailbox.close()
        self._worker.join(timeout=5.0)
        self.tiles.close()
        super().destroy_node()


def fix_problem(msg: NavSatFix) -> str:
    """Why a fix cannot place the vehicle ("" when it can)."""
    if msg.status.status < NavSatStatus.STATUS_FIX:
        return f"status {_FIX_STATUS.get(msg.status.status, msg.status.status)}: no position"
    if not (math.isfinite(msg.latitude) and math.isfinite(msg.longitude)):
        return f"non-finite position: latitude {msg.latitude}, longitude {msg.longitude}"
    if abs(msg.latitude) > 90.0 or abs(msg.longitude) > 180.0:
        return f"position out of range: latitude {msg.latitude}, longitude {msg.longitude}"
    return ""


def heading_yaw(msg: Imu) -> float:
    """ENU yaw of an Imu orientation; ValueError with the reason when it has none or is not a rotation."""
    if msg.orientation_covariance[0] == -1.0:
        raise ValueError("orientation_covariance[0] is -1: the message carries no orientation")
    q = msg.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if math.isfinite(norm) and norm > 1e-9 and abs(norm - 1.0) > 0.01:
        raise ValueError(f"orientation quaternion has norm {norm:.4g}, not 1: not a rotation")
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def _map_opener(path: str, map_format: str) -> Callable[[], RoadSource]:
    """What the tile holder opens the map with. The file is opened here, before the node spins: a map that
    is missing or unreadable stops the start (MapError) instead of leaving a node that can never validate.
    An empty ``map_file`` means no map and stays a diagnostic, like a tile that fails to load later."""
    if not path:
        def no_map() -> RoadSource:
            raise MapError("parameter map_file is empty")
        return no_map
    source = open_map(Path(path), map_format=map_format)
    return lambda: source


def _argument_parser() -> argparse.ArgumentParser:
    """The node's own command line: nothing but --help; everything for ROS goes after --ros-args."""
    return argparse.ArgumentParser(prog=NODE_NAME, description=DESCRIPTION, epilog=usage_epilog(),
                                   usage=f"{NODE_NAME} [-h] [--ros-args ...]",
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run mapval_ros mapval_validator [--ros-args ...]`` (also ``validator``) / ``mapval node``."""
    argv = list(args) if args is not None else sys.argv
    use_shipped_profile()  # the overlays are 6 MiB: node/transport.py
    try:
        own = remove_ros_args(argv)[1:]
        _, unknown = _argument_parser().parse_known_args(own)  # --help prints the usage and exits 0 here
        if unknown:
            raise ConfigError(f"unrecognized arguments: {' '.join(unknown)} (ROS arguments go after --ros-args; "
                              "see --help)")
        rclpy.init(args=argv)
    except rclpy._rclpy_pybind11.RCLError as exc:  # a malformed -p, -r or --params-file
        print(f"{NODE_NAME}: error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return 2
    try:
        node = ValidatorNode()
    except (MapvalError, rclpy.exceptions.ParameterException) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        shut_down()
        return 2
    spin(node)
    return 0


if __name__ == "__main__":
    sys.exit(main())
