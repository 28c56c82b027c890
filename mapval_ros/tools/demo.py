"""``mapval demo``: the validator node and the replayer as separate processes, watched like a user would.

With a checked :class:`~mapval_ros.tools.demo_plan.DemoPlan` (the sample bag,
its topics, the map), :func:`run_demo`:

1. starts ``mapval node`` (its own process) with the bag's ``mapval_params.yaml`` and
   remaps onto the bag's topics;
2. waits for the node to appear in the graph (discovery, with a timeout);
3. starts ``mapval replay`` (its own process) on the topics the node reads;
4. shows ``/diagnostics`` with the monitor and writes every overlay as a PNG;
5. when the replay is over and every frame is accounted for, stops the node with
   SIGINT (as Ctrl-C) and writes a summary (frames, each alarm raised and cleared, mean metrics).

Every process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and, unless
the caller chose another, the shipped Fast DDS profile with a 16 MiB
shared-memory segment (:mod:`mapval_ros.node.transport`).
"""

from __future__ import annotations

import functools
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from ..node.teardown import shut_down
from ..node.transport import PROFILES_VARIABLE, use_shipped_profile
from ..runtime.settings import NODE_NAME
from ..runtime.status import VALIDATION_TASK, status_name
from .demo_plan import BAG_TOPICS, CAMERA_IMAGE_TOPIC, FRAME_NAME_TOPIC, DemoError, DemoPlan, stamp_key
from .demo_summary import DemoRecord, DemoSummary

if TYPE_CHECKING:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import Image

VALIDATION = status_name(NODE_NAME, VALIDATION_TASK)
OVERLAY_TOPICS = {"bev": f"/{NODE_NAME}/overlay", "camera": f"/{NODE_NAME}/overlay_camera"}


def node_command(plan: DemoPlan) -> list[str]:
    """``mapval node`` with the bag's parameters and remaps onto its topics; the camera image raw or compressed."""
    sample, counts = plan.sample, plan.counts
    command = [sys.executable, "-m", "mapval_ros", "node", "--map", str(sample.map_file)]
    if sample.params is not None:
        command += ["--params-file", str(sample.params)]
    # every overlay is drawn and written
    command += ["--ros-args", "-p", "overlay_max_hz:=0.0", "-r", f"segmentation:={plan.segmentation_topic}"]
    for name, topic in {**BAG_TOPICS, "frame_name": FRAME_NAME_TOPIC}.items():
        command += ["-r", f"{name}:={topic}"]
    if CAMERA_IMAGE_TOPIC in counts or f"{CAMERA_IMAGE_TOPIC}/compressed" in counts:  # the camera overlay on it
        transport = "raw" if CAMERA_IMAGE_TOPIC in counts else "compressed"
        command += [
            "-r",
            f"image:={CAMERA_IMAGE_TOPIC}",
            "-p",
            "camera_image:=true",
            "-p",
            f"image_transport:={transport}",
        ]
    return command


def replayed_topics(plan: DemoPlan) -> list[str]:
    camera = [t for t in (CAMERA_IMAGE_TOPIC, f"{CAMERA_IMAGE_TOPIC}/compressed") if t in plan.counts][:1]
    names = [FRAME_NAME_TOPIC] if FRAME_NAME_TOPIC in plan.counts else []
    return [plan.segmentation_topic, *BAG_TOPICS.values(), *camera, *names]


def ros_environment() -> dict[str, str]:
    """The environment of every process the demo starts (and of the demo itself)."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_shipped_profile(env)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _stop(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def _node_error(log: Path) -> str:
    """The node's own one-line reason for not starting, from its log ("" when it gave none)."""
    lines = [line for line in _tail(log, 50).splitlines() if line.startswith(f"{NODE_NAME}: error: ")]
    return lines[-1].removeprefix(f"{NODE_NAME}: error: ") if lines else ""


class _OverlayWriter:
    """Writes every overlay the node publishes as ``overlays/frame<k>_<stamp>_<kind>.png``."""

    def __init__(self, plan: DemoPlan, folder: Path) -> None:
        self.plan, self.folder, self.written = plan, folder, 0
        folder.mkdir(parents=True, exist_ok=True)

    def subscribe(self, node: Node) -> None:
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import Image

        for kind, topic in OVERLAY_TOPICS.items():
            node.create_subscription(Image, topic, functools.partial(self.save, kind), QoSProfile(depth=10))

    def save(self, kind: str, msg: Image) -> None:
        import cv2

        if msg.encoding != "rgb8":
            return
        rgb = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
        stamp = stamp_key(msg.header.stamp)
        index = self.plan.frame_of(stamp)
        name = f"frame{index:04d}_{stamp}" if index is not None else stamp
        cv2.imwrite(str(self.folder / f"{name}_{kind}.png"), rgb[:, :, ::-1])
        self.written += 1


def _wait_for_node(node: Node, node_proc: subprocess.Popen, plan: DemoPlan, log: Path, timeout: float) -> None:
    """Spin until the validator reads the segmentation topic and publishes diagnostics and overlays."""
    import rclpy

    deadline = time.monotonic() + timeout
    while not (
        node.count_subscribers(plan.segmentation_topic) > 0
        and node.count_publishers("/diagnostics") > 0
        and node.count_publishers(OVERLAY_TOPICS["bev"]) > 0
    ):
        if node_proc.poll() is not None:
            reason = _node_error(log)
            raise DemoError(
                f"the validator node did not start: {reason}"
                if reason
                else f"the validator node exited with code {node_proc.returncode}:\n{_tail(log)}"
            )
        if time.monotonic() > deadline:
            raise DemoError(f"the validator node did not appear within {timeout:g} s:\n{_tail(log)}")
        rclpy.spin_once(node, timeout_sec=0.1)


def replay_command(plan: DemoPlan, discovery_timeout: float) -> list[str]:
    """``mapval replay`` of the topics the node reads, once the node subscribes."""
    return [
        sys.executable,
        "-m",
        "mapval_ros",
        "replay",
        str(plan.sample.bag),
        "--rate",
        str(plan.rate),
        "--topics",
        *replayed_topics(plan),
        "--wait-for-subscribers",
        "1",
        "--wait-timeout",
        str(discovery_timeout),
    ]


def _watch(
    node: Node, record: DemoRecord, node_proc: subprocess.Popen, replay_proc: subprocess.Popen, stream: IO[str]
) -> None:
    """The monitor on ``stream`` until the replay is over and every frame is accounted for (or 10 s more)."""
    import rclpy

    from ..node.diagnostics import values_of
    from .monitor import level_of, run_monitor

    summary = record.summary
    replay_done = [math.inf]

    def on_array(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == VALIDATION:
                record.add(stamp_key(array.header.stamp), level_of(status.level), status.message, values_of(status))

    def finished() -> bool:
        if replay_proc.poll() is not None and math.isinf(replay_done[0]):
            replay_done[0] = time.monotonic()
        if node_proc.poll() is not None:
            return True
        accounted = summary.frames_processed + summary.frames_dropped >= summary.frames_in_bag
        return not math.isinf(replay_done[0]) and (accounted or time.monotonic() - replay_done[0] > 10)

    run_monitor(node, "/diagnostics", prefix=NODE_NAME, stream=stream, on_array=on_array, stop=finished)
    for _ in range(10):  # the overlays of the last frame may still be on their way
        rclpy.spin_once(node, timeout_sec=0.05)


def run_demo(plan: DemoPlan, out: Path, stream: IO[str] | None = None, discovery_timeout: float = 30.0) -> DemoSummary:
    """Run node + replayer on ``plan``, show the monitor on ``stream``, write overlays and the summary to ``out``."""
    import rclpy

    stream = stream if stream is not None else sys.stdout
    sample, seg_topic = plan.sample, plan.segmentation_topic
    record = DemoRecord(
        plan, DemoSummary(str(sample.bag), str(sample.map_file), seg_topic, plan.counts[seg_topic], out=str(out))
    )
    overlays = _OverlayWriter(plan, out / "overlays")
    env = ros_environment()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", PROFILES_VARIABLE)})
    node_log, replay_log = out / "node.log", out / "replay.log"
    node_proc = subprocess.Popen(node_command(plan), stdout=node_log.open("w"), stderr=subprocess.STDOUT, env=env)
    replay_proc: subprocess.Popen | None = None
    rclpy.init()
    node = None
    try:
        node = rclpy.create_node("mapval_demo")
        overlays.subscribe(node)
        _wait_for_node(node, node_proc, plan, node_log, discovery_timeout)
        print(
            f"mapval demo: validator node up (pid {node_proc.pid}); replaying {sample.bag} at {plan.rate:g}x",
            file=stream,
            flush=True,
        )
        replay_proc = subprocess.Popen(
            replay_command(plan, discovery_timeout), stdout=replay_log.open("w"), stderr=subprocess.STDOUT, env=env
        )
        _watch(node, record, node_proc, replay_proc, stream)
        record.summary.overlays_written = overlays.written
    finally:
        # The replayer and the node leave first, while this process's participant is idle, then this one:
        # Fast DDS can deadlock destroying a participant while another removes its endpoints (node/teardown.py).
        if replay_proc is not None:
            _stop(replay_proc)
        node_code = _stop(node_proc)
        shut_down(node)
    if replay_proc.returncode != 0:
        raise DemoError(f"the replayer failed (exit {replay_proc.returncode}):\n{_tail(replay_log)}")
    if node_code != 0:
        raise DemoError(f"the validator node exited with code {node_code}:\n{_tail(node_log)}")
    return record.finish(out)
