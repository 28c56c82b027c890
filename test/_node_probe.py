"""Support for the validator node tests: the node in its own process, a probe node in the test process.

The probe publishes camera_info, fixes, headings and segmentation frames the way
a perception stack would, and collects /diagnostics and the overlays. Every wait
is for a condition with a timeout (discovery, a diagnostic with a given stamp),
never a fixed sleep.
"""

from __future__ import annotations

import array
import itertools
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix, NavSatStatus

from mapval_ros.geo import GeoPose, yaw_to_quaternion
from mapval_ros.image_messages.rosimage import array_to_image
from mapval_ros.node.diagnostics import values_of as values
from mapval_ros.node.teardown import shut_down
from mapval_ros.resources import config_path
from mapval_ros.runtime.settings import NODE_NAME
from mapval_ros.runtime.status import INPUTS_TASK, VALIDATION_TASK, status_name
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION

#: How long the probe waits for an answer of the node: far beyond what a loaded machine takes, never reached when
#: the node works (a stalled process on a busy 2-core machine was seen to take over 10 s).
ANSWER_TIMEOUT_S = 60.0
#: A parameter request unanswered this long is sent again (:func:`parameter_answer`).
RESEND_S = 2.0

#: A DDS domain of this test run's own, so nodes of other test runs on this machine are not in our graph.
DOMAIN_ID = os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
#: The shipped Fast DDS profile (16 MiB shared memory), as README recommends for images between processes:
#: with the default 512 KiB segment, bursts of frames overflow it and reliable QoS repairs the lost
#: samples (also small ones like fixes on the same connection) only hundreds of milliseconds later.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_path("fastdds_localhost.xml")))

CALIBRATION = EXAMPLE_CALIBRATION["intrinsic"]
EXTRINSIC = {k: v for k, v in EXAMPLE_CALIBRATION["extrinsic"].items() if k != "baseline"}
REMAPS = [
    "-r",
    "segmentation:=/probe/segmentation",
    "-r",
    "camera_info:=/probe/camera_info",
    "-r",
    "fix:=/probe/fix",
    "-r",
    "heading:=/probe/heading",
    "-r",
    "image:=/probe/image",
    "-r",
    "frame_name:=/probe/frame_name",
]
VALIDATION = status_name(NODE_NAME, VALIDATION_TASK)
INPUTS = status_name(NODE_NAME, INPUTS_TASK)


#: A camera at 10 Hz: beyond the default max_nearest_age, so a frame never takes the previous frame's fix.
FRAME_STEP_S = 0.1
#: Beyond max_pose_age: no fix or heading (a bad one included) sent at one stamp serves a frame at another.
FAR_STEP_S = 100.0


#: Where the first :class:`Stamps` begins; each further one begins ``STAMP_SPAN_S`` later, so no two meet.
STAMP_BASE = 1_600_000_000.0
STAMP_SPAN_S = 10_000_000.0
_stamp_bases = itertools.count(STAMP_BASE, STAMP_SPAN_S)


class Stamps:
    """Stamps ``base + step * n`` for n = 1, 2, ...: one object per test module, each at a base of its own.

    A node serving the whole module sees them increase across its tests. Rounded to the millisecond, so a stamp
    equals a received header's ``sec + 1e-9 * nanosec`` rounded the same way.
    """

    def __init__(self, step: float = FRAME_STEP_S) -> None:
        self._base, self._step, self._count = next(_stamp_bases), step, itertools.count(1)

    def __call__(self) -> float:
        return round(self._base + self._step * next(self._count), 3)


def to_time(stamp: float) -> Time:
    sec = int(math.floor(stamp))
    return Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9)) % 1_000_000_000)


def camera_info(width: int = 2048, height: int = 1024, k: list[float] | None = None) -> CameraInfo:
    info = CameraInfo()
    info.header.frame_id = "camera"
    info.width, info.height = width, height
    c = CALIBRATION
    info.k = k if k is not None else [c["fx"], 0.0, c["u0"], 0.0, c["fy"], c["v0"], 0.0, 0.0, 1.0]
    info.p = [c["fx"], 0.0, c["u0"], 0.0, 0.0, c["fy"], c["v0"], 0.0, 0.0, 0.0, 1.0, 0.0]
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    return info


def fix_msg(stamp: float, lat: float, lon: float, status: int = NavSatStatus.STATUS_FIX) -> NavSatFix:
    msg = NavSatFix()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = "gps"
    msg.status.status = status
    msg.status.service = NavSatStatus.SERVICE_GPS
    msg.latitude, msg.longitude, msg.altitude = lat, lon, 100.0
    return msg


def heading_msg(stamp: float, quaternion: tuple[float, float, float, float]) -> Imu:
    msg = Imu()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = "gps"
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = quaternion
    return msg


def image_msg(stamp: float, labels: np.ndarray, encoding: str = "mono8") -> Image:
    fields = array_to_image(labels, encoding)
    msg = Image()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = "camera"
    msg.height, msg.width, msg.encoding = fields.height, fields.width, fields.encoding
    msg.is_bigendian, msg.step = fields.is_bigendian, fields.step
    msg.data = array.array("B", fields.data)  # one copy; assigning bytes converts element by element
    return msg


def ros_env() -> dict[str, str]:
    return dict(
        os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_PYTHON_CHECK_FIELDS="1", PYTHONUNBUFFERED="1"
    )


def start_node(
    map_file: Path | str | None, *params: str, log: Path, params_file: Path | None = None, remaps: list[str] = REMAPS
) -> subprocess.Popen:
    """``mapval node`` in its own process with the probe's remaps, a parameters file and extra ``-p`` parameters
    (no --map for None)."""
    args = [sys.executable, "-m", "mapval_ros", "node", *(["--map", str(map_file)] if map_file is not None else [])]
    args += ["--params-file", str(params_file)] if params_file is not None else []
    args += ["--ros-args", *remaps]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT, env=ros_env())


def stop_node(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(2)  # SIGINT, as Ctrl-C
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def parameter_answer(
    client: AsyncParameterClient,
    send: Callable[[AsyncParameterClient], Future],
    what: str,
    wait: Callable[[Callable[[], bool], float, str], object],
):
    """The answer to a request ``send`` makes on ``client``, the request sent again while none comes.

    ``wait_for_services`` sees the node's request reader, but the node may not have matched this client's
    response reader yet, and a response sent to no reader is lost (DDS keeps none for a late reader): a
    request unanswered for :data:`RESEND_S` is sent again (get and set are idempotent), until
    :data:`ANSWER_TIMEOUT_S`. ``wait(condition, timeout, what)`` waits for a condition while the client's node
    spins.
    """
    assert client.wait_for_services(timeout_sec=ANSWER_TIMEOUT_S), f"{what}: the parameter services"
    sent = [send(client)]
    resend_at = time.monotonic() + RESEND_S

    def answered() -> bool:
        nonlocal resend_at
        if any(f.done() for f in sent):
            return True
        if time.monotonic() >= resend_at:
            sent.append(send(client))
            resend_at = time.monotonic() + RESEND_S
        return False

    wait(answered, ANSWER_TIMEOUT_S, what)
    return next(f for f in sent if f.done()).result()


class Probe:
    """Publishes the node's inputs and records its outputs, spinning on its own thread."""

    def __init__(
        self, name: str = "probe", reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE, overlays: bool = True
    ) -> None:
        """``overlays``: subscribe to both overlays (the node draws them only while someone does)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        qos = QoSProfile(depth=10, reliability=reliability)
        self.pub_seg = self.node.create_publisher(Image, "/probe/segmentation", qos)
        self.pub_info = self.node.create_publisher(CameraInfo, "/probe/camera_info", qos)
        self.pub_fix = self.node.create_publisher(NavSatFix, "/probe/fix", qos)
        self.pub_heading = self.node.create_publisher(Imu, "/probe/heading", qos)
        self.pub_image = self.node.create_publisher(Image, "/probe/image", qos)
        self.diagnostics: list[DiagnosticArray] = []
        self.overlays: dict[str, list[Image]] = {"bev": [], "camera": []}
        self._cond = threading.Condition()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, QoSProfile(depth=200))
        if overlays:
            self.node.create_subscription(Image, f"/{NODE_NAME}/overlay", lambda m: self._on_overlay("bev", m), 10)
            self.node.create_subscription(
                Image, f"/{NODE_NAME}/overlay_camera", lambda m: self._on_overlay("camera", m), 10
            )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context was shut down
            pass

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self._cond:
            self.diagnostics.append(msg)
            self._cond.notify_all()

    def _on_overlay(self, kind: str, msg: Image) -> None:
        with self._cond:
            self.overlays[kind].append(msg)
            self._cond.notify_all()

    def wait(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
                self._cond.wait(min(left, 0.1))

    def wait_for_node(self, timeout: float = ANSWER_TIMEOUT_S, overlays: bool = True) -> None:
        """Discovery: every input matched by the node and its outputs matched by us."""
        pubs = [self.pub_seg, self.pub_info, self.pub_fix, self.pub_heading]
        self.wait(
            lambda: (
                all(p.get_subscription_count() > 0 for p in pubs)
                and (not overlays or self.node.count_publishers(f"/{NODE_NAME}/overlay") > 0)
                and self.node.count_publishers("/diagnostics") > 0
            ),
            timeout,
            "the node's topics to match",
        )

    def send_pose(self, stamp: float, pose: GeoPose) -> None:
        self.pub_fix.publish(fix_msg(stamp, pose.lat, pose.lon))
        self.pub_heading.publish(heading_msg(stamp, yaw_to_quaternion(pose.yaw)))

    def diagnostic_at(self, stamp: float, timeout: float = ANSWER_TIMEOUT_S) -> DiagnosticArray:
        """The DiagnosticArray whose header stamp is ``stamp`` (one per processed frame)."""
        t = to_time(stamp)
        found: list[DiagnosticArray] = []

        def ready() -> bool:
            found[:] = [d for d in self.diagnostics if d.header.stamp == t]
            return bool(found)

        self.wait(ready, timeout, f"diagnostics stamped {stamp}")
        return found[0]

    def send_frame(self, stamp: float, labels: np.ndarray, pose: GeoPose) -> DiagnosticArray:
        """camera_info, fix, heading and the frame at ``stamp``; returns the frame's diagnostics."""
        self.pub_info.publish(camera_info())
        self.send_pose(stamp, pose)
        self.pub_seg.publish(image_msg(stamp, labels))
        return self.diagnostic_at(stamp)

    def send_until_validated(
        self, stamps: Callable[[], float], labels: np.ndarray, pose: GeoPose, attempts: int = 40
    ) -> tuple[float, DiagnosticArray]:
        """Send the frame (a new stamp each time) until it is validated, always at the pose of its own stamp.

        Topics are not ordered against each other: a first frame may overtake the first camera_info, and
        the first messages after discovery can take a heartbeat longer than pose_wait_s (then "no pose").
        """
        for _ in range(attempts):
            stamp = stamps()
            array = self.send_frame(stamp, labels, pose)
            status = status_of(array, VALIDATION)
            if "ios" in values(status):
                assert float(values(status)["pose_age_s"]) == 0.0, values(status)
                return stamp, array
            assert status.message.startswith(("no camera_info", "no pose")), status.message
        raise AssertionError(f"no frame validated in {attempts} attempts")

    def parameter_answer(self, send: Callable[[AsyncParameterClient], Future], what: str, node: str = NODE_NAME):
        """The answer to a request ``send`` makes on a parameter client of ``node`` (:func:`parameter_answer`)."""
        return parameter_answer(AsyncParameterClient(self.node, node), send, what, self.wait)

    def set_parameter(self, name: str, value, node: str = NODE_NAME):
        """Set one parameter of ``node`` through its parameter services; the SetParametersResult."""
        answer = self.parameter_answer(
            lambda c: c.set_parameters([Parameter(name, value=value)]), f"setting {name}", node
        )
        return answer.results[0]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        shut_down(self.node, context=self.context)
        self._thread.join(timeout=5)


@contextmanager
def node_and_probe(
    map_file: Path | str | None,
    *params: str,
    log: Path,
    name: str,
    params_file: Path | None = None,
    overlays: bool = True,
) -> Iterator[Probe]:
    """``mapval node`` in its own process and a :class:`Probe` matched with it.

    After the body the node must still be running, and it must stop cleanly (exit 0) on SIGINT.
    The node stops before the probe leaves ROS, so that neither tears down its participant while
    the other removes its endpoints (Fast DDS can deadlock then: mapval_ros/node/teardown.py).
    """
    proc = start_node(map_file, *params, log=log, params_file=params_file)
    probe = Probe(name, overlays=overlays)
    try:
        probe.wait_for_node(overlays=overlays)
        yield probe
        assert proc.poll() is None, "the node died: " + log.read_text()
    finally:
        code = stop_node(proc)
        probe.close()
        assert code == 0, log.read_text()


def status_of(array: DiagnosticArray, name: str):
    return next(s for s in array.status if s.name == name)


class TownFrames:
    """The synthetic town's map (or the given map) and ray-cast label frames at poses on its roads (labelIds)."""

    def __init__(
        self,
        directory: Path,
        count: int = 3,
        size: tuple[int, int] = (512, 256),
        seed: int = 3,
        map_file: Path | None = None,
    ) -> None:
        from mapval_ros.map import open_map
        from mapval_ros.synth.generate import sample_poses, world_tile
        from mapval_ros.synth.map_error import MapDistortion
        from mapval_ros.synth.raycast import render
        from mapval_ros.synth.town import write_town
        from mapval_ros.synth.world import GroundRaster, place_parked_cars
        from mapval_ros.validation.camera import CameraModel

        self.map_file = map_file or write_town(Path(directory) / "town.osm")
        self.source = open_map(self.map_file)
        min_lon, min_lat, max_lon, max_lat = self.source.bbox
        self.center = (0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon))
        big = (
            self.source.tile(*self.center, 800.0)
            if map_file is None
            else world_tile(self.source, MapDistortion(), np.random.default_rng(0))[0]  # the map as it is
        )
        self.camera = CameraModel.from_json({"extrinsic": EXTRINSIC, "intrinsic": CALIBRATION}).scaled(*size)
        rng = np.random.default_rng(seed)
        self.poses: list[GeoPose] = []
        self.labels: list[np.ndarray] = []
        for pose, _ in sample_poses(big, count, rng):
            frame = render(self.camera, GroundRaster(big, pose.x, pose.y), place_parked_cars(big, pose, rng), pose, rng)
            lat, lon = big.frame.to_geodetic(pose.x, pose.y)
            self.poses.append(GeoPose(float(lat), float(lon), pose.yaw))
            self.labels.append(frame.labels)
