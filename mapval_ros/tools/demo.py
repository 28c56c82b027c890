"""``mapval demo``: the validator node and the replayer as separate processes, watched like a user would.

The demo finds the sample bag (``bags/`` in the source tree, or one given), or
generates one on the spot from the synthetic town (``mapval synth`` then
``mapval convert``), checks everything it needs before it starts anything
(:func:`prepare`: the bag, its topics, the map), then:

1. starts ``mapval node`` (its own process) with the bag's ``mapval_params.yaml`` and
   remaps onto the bag's topics;
2. waits for the node to appear in the graph (discovery, with a timeout);
3. starts ``mapval replay`` (its own process) on the topics the node reads;
4. shows ``/diagnostics`` with the monitor and writes every overlay as a PNG;
5. when the replay is over and every frame is accounted for, stops the node with
   SIGINT (as Ctrl-C) and writes a summary (frames, each alarm raised and cleared, mean metrics).

Frames are named by their index in the bag (the order of the segmentation
messages, as the README's tables count them) beside their header stamp.

Every process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and, unless
the caller chose another, the shipped Fast DDS profile with a 16 MiB
shared-memory segment (README: images between processes).
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import IO

import numpy as np
import yaml

from ..runtime.alarms import Level, default_alarms
from ..errors import MapvalError
from ..validation.metrics import metrics_text
from ..node.teardown import shut_down
from ..node.transport import PROFILES_VARIABLE, use_shipped_profile

#: The topics of a converted bag the node reads, by the node's (remappable) input name.
BAG_TOPICS = {"camera_info": "/camera/camera_info", "fix": "/gps/fix", "heading": "/gps/heading"}
CAMERA_IMAGE_TOPIC = "/camera/image_raw"
SEGMENTATION_TOPICS = {"prediction": "/segmentation/prediction", "ground_truth": "/segmentation/ground_truth"}
VALIDATION = "mapval_validator: road validation"
#: One raised alarm in a validation status's message ("false-positive road: IoS 0.78 < 0.85", parts joined by
#: "; "): its meaning, the metric and value against the threshold of its level (WARN's, or ERROR's, lower).
_ALARM_PART = re.compile(r"(?P<meaning>{}): (?P<text>(?P<label>\S+) \S+ (?:<|>=) (?P<threshold>[0-9.]+))".format(
    "|".join(re.escape(a.meaning) for a in default_alarms())))


class DemoError(MapvalError):
    """The demo could not run: no sample, a process that did not start or died."""


@dataclass(frozen=True)
class Sample:
    bag: Path
    map_file: Path
    params: Path | None


@dataclass(frozen=True)
class DemoPlan:
    """What the demo will play, checked before anything starts: the sample, the topic, the frames' stamps."""

    sample: Sample
    segmentation_topic: str
    counts: dict[str, int]
    #: Header stamps (``sec.nanosec``) of the segmentation frames in bag order: frame k is the k-th.
    frame_stamps: tuple[str, ...]
    rate: float

    def frame_of(self, stamp: str) -> int | None:
        return self._index.get(stamp)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {s: k for k, s in enumerate(self.frame_stamps)}



@dataclass
class DemoSummary:
    bag: str
    map_file: str
    segmentation_topic: str
    frames_in_bag: int
    frames_processed: int = 0
    frames_validated: int = 0
    frames_dropped: int = 0
    alarms_raised: int = 0
    #: One entry per alarm raised (an alarm that goes from WARN to ERROR is raised again): alarm, metric and
    #: value against its threshold, frame index, stamp.
    raised: list[dict] = field(default_factory=list)
    alarms_cleared: int = 0
    cleared: list[dict] = field(default_factory=list)
    mean_ios: float = math.nan
    mean_iom: float = math.nan
    mean_dice: float = math.nan
    overlays_written: int = 0
    out: str = ""
    frames: list[dict] = field(default_factory=list)

    def lines(self) -> list[str]:
        def at(event: dict) -> str:
            return f"frame {event['frame']} ({event['stamp']})" if event["frame"] is not None else event["stamp"]

        return [
            f"mapval demo: {self.bag} against {self.map_file} ({self.segmentation_topic})",
            f"  frames: {self.frames_in_bag} in the bag, {self.frames_processed} processed, "
            f"{self.frames_validated} validated, {self.frames_dropped} dropped",
            f"  alarms raised: {self.alarms_raised}",
            *(f"    {event['alarm']} at {at(event)}: {event['message']}" for event in self.raised),
            f"  alarms cleared: {self.alarms_cleared}",
            *(f"    {event['alarm']} at {at(event)}" for event in self.cleared),
            f"  mean {metrics_text(self.mean_ios, self.mean_iom, self.mean_dice)}",
            f"  overlays: {self.overlays_written} PNG in {Path(self.out) / 'overlays'}",
            f"  summary: {Path(self.out) / 'summary.json'}",
        ]


def bag_message_counts(bag: Path) -> dict[str, int]:
    """Messages per topic from a rosbag2 ``metadata.yaml``."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in info["topics_with_message_count"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise DemoError(f"{bag}: not a rosbag2 bag ({exc})") from exc


def sample_at(bag: Path, map_file: Path | None = None) -> Sample:
    """The bag ``bag`` with ``map_file``, or the OSM map in the bag folder or beside it."""
    if not (bag / "metadata.yaml").is_file():
        raise DemoError(f"{bag} is not a rosbag2 bag (no metadata.yaml)")
    if map_file is not None:
        return Sample(bag, map_file, _params_of(bag))
    maps = [p for folder in (bag, bag.parent) for p in sorted(folder.iterdir())
            if p.is_file() and p.name.endswith((".osm", ".osm.pbf", ".sqlite"))]
    if not maps:
        raise DemoError(f"no map (.osm, .osm.pbf, .sqlite) in or beside {bag}; pass --map")
    return Sample(bag, maps[0], _params_of(bag))


def _params_of(bag: Path) -> Path | None:
    params = bag / "mapval_params.yaml"
    return params if params.is_file() else None


def find_sample(root: Path) -> Sample | None:
    """The first bag under ``root`` (a folder with metadata.yaml) with a map in it or beside it."""
    if not root.is_dir():
        return None
    for metadata in sorted(root.rglob("metadata.yaml")):
        try:
            return sample_at(metadata.parent)
        except DemoError:
            continue
    return None


#: How the sample bag in bags/ was made (bags/README.md has the same as commands): ``mapval synth``
#: with these arguments, then ``mapval convert --compress zstd``. Its error schedule makes the demo
#: raise and clear a false-positive and a false-negative alarm, and with the latter the dice alarm.
SAMPLE_SYNTH = {"frames": 20, "size": (512, 256), "seed": 5, "errors": "none*2,fp:16x4*4,none*5,fn:16x3.5*4,none*5"}


def generate_sample(work: Path) -> Sample:
    """The sample bag of bags/, made here and now (the same messages): for an install without bags/."""
    from ..bag.convert import ConvertOptions, convert
    from ..synth.generate import PREDICTIONS_DIR, synthesize

    dataset = work / "cityscapes"
    synthesize(dataset, **SAMPLE_SYNTH)
    bags = work / "bags"
    convert(dataset, ConvertOptions(out=bags, predictions=dataset / PREDICTIONS_DIR, compress="zstd", force=True))
    metadata = sorted(bags.rglob("metadata.yaml"))
    if not metadata:
        raise DemoError(f"converting the generated dataset in {dataset} wrote no bag")
    bag = metadata[0].parent
    return Sample(bag, dataset / "town.osm", _params_of(bag))


def frame_stamps(bag: Path, topic: str) -> tuple[str, ...]:
    """Header stamps of the messages on ``topic`` in bag order (what the node's diagnostics are stamped with)."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    from ..bag.messages import TYPESTORE

    try:
        with Reader(bag) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            return tuple(_stamp_key(TYPESTORE.deserialize_cdr(data, conn.msgtype).header.stamp)
                         for conn, _, data in reader.messages(connections=connections))
    except (ReaderError, OSError) as exc:
        raise DemoError(f"cannot read {bag}: {exc}") from None


def prepare(sample: Sample, segmentation: str = "prediction", rate: float = 1.0) -> DemoPlan:
    """Check what the demo needs before it starts a process or writes a file: the bag and its topic, the map
    (opened once, as the node will); a :class:`MapvalError` with the reason otherwise."""
    from ..map import open_map

    seg_topic = SEGMENTATION_TOPICS[segmentation]
    counts = bag_message_counts(sample.bag)
    if seg_topic not in counts:
        raise DemoError(f"{sample.bag} has no {seg_topic} (topics: {', '.join(sorted(counts))})")
    open_map(sample.map_file).close()
    return DemoPlan(sample, seg_topic, counts, frame_stamps(sample.bag, seg_topic), rate)


def node_command(plan: DemoPlan) -> list[str]:
    """``mapval node`` with the bag's parameters and remaps onto its topics; the camera image raw or compressed."""
    sample, counts = plan.sample, plan.counts
    command = [sys.executable, "-m", "mapval_ros", "node", "--map", str(sample.map_file)]
    if sample.params is not None:
        command += ["--params-file", str(sample.params)]
    # every overlay is drawn and written
    command += ["--ros-args", "-p", "overlay_max_hz:=0.0", "-r", f"segmentation:={plan.segmentation_topic}"]
    for name, topic in BAG_TOPICS.items():
        command += ["-r", f"{name}:={topic}"]
    if CAMERA_IMAGE_TOPIC in counts or f"{CAMERA_IMAGE_TOPIC}/compressed" in counts:  # the camera overlay on it
        transport = "raw" if CAMERA_IMAGE_TOPIC in counts else "compressed"
        command += ["-r", f"image:={CAMERA_IMAGE_TOPIC}", "-p", "camera_image:=true",
                    "-p", f"image_transport:={transport}"]
    return command


def replayed_topics(plan: DemoPlan) -> list[str]:
    camera = [t for t in (CAMERA_IMAGE_TOPIC, f"{CAMERA_IMAGE_TOPIC}/compressed") if t in plan.counts][:1]
    return [plan.segmentation_topic, *BAG_TOPICS.values(), *camera]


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


def _stamp_key(stamp) -> str:
    return f"{stamp.sec}.{stamp.nanosec:09d}"


def active_alarms(message: str) -> dict[str, re.Match]:
    """The alarms a validation status reports as raised, by meaning: its message lists one
    ``"<meaning>: ..."`` part per raised alarm, joined by ``"; "`` (an OK frame's message names none)."""
    return {match["meaning"]: match for match in map(_ALARM_PART.match, message.split("; ")) if match}


def _node_error(log: Path) -> str:
    """The node's own one-line reason for not starting, from its log ("" when it gave none)."""
    lines = [line for line in _tail(log, 50).splitlines() if line.startswith("mapval_validator: error: ")]
    return lines[-1].removeprefix("mapval_validator: error: ") if lines else ""


def run_demo(plan: DemoPlan, out: Path, stream: IO[str] | None = None,
             discovery_timeout: float = 30.0) -> DemoSummary:
    """Run node + replayer on ``plan``, show the monitor on ``stream``, write overlays and the summary to ``out``."""
    import cv2
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Image

    from ..node.diagnostics import values_of
    from .monitor import level_of, run_monitor

    stream = stream if stream is not None else sys.stdout
    sample, seg_topic, rate = plan.sample, plan.segmentation_topic, plan.rate
    summary = DemoSummary(str(sample.bag), str(sample.map_file), seg_topic, plan.counts[seg_topic], out=str(out))
    overlays = out / "overlays"
    overlays.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", PROFILES_VARIABLE)})
    node_log = out / "node.log"
    replay_log = out / "replay.log"
    node_proc = subprocess.Popen(node_command(plan), stdout=node_log.open("w"), stderr=subprocess.STDOUT, env=env)
    replay_proc: subprocess.Popen | None = None
    rclpy.init()
    node = None
    try:
        node = rclpy.create_node("mapval_demo")
        written = {"n": 0}

        def save(kind: str, msg: Image) -> None:
            if msg.encoding != "rgb8":
                return
            rgb = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
            stamp = _stamp_key(msg.header.stamp)
            index = plan.frame_of(stamp)
            name = f"frame{index:04d}_{stamp}" if index is not None else stamp
            cv2.imwrite(str(overlays / f"{name}_{kind}.png"), rgb[:, :, ::-1])
            written["n"] += 1

        node.create_subscription(Image, "/mapval_validator/overlay", lambda m: save("bev", m), QoSProfile(depth=10))
        node.create_subscription(Image, "/mapval_validator/overlay_camera", lambda m: save("camera", m),
                                 QoSProfile(depth=10))
        deadline = time.monotonic() + discovery_timeout
        while not (node.count_subscribers(seg_topic) > 0 and node.count_publishers("/diagnostics") > 0
                   and node.count_publishers("/mapval_validator/overlay") > 0):
            if node_proc.poll() is not None:
                reason = _node_error(node_log)
                raise DemoError(f"the validator node did not start: {reason}" if reason else
                                f"the validator node exited with code {node_proc.returncode}:\n{_tail(node_log)}")
            if time.monotonic() > deadline:
                raise DemoError(f"the validator node did not appear within {discovery_timeout:g} s:\n{_tail(node_log)}")
            rclpy.spin_once(node, timeout_sec=0.1)
        print(f"mapval demo: validator node up (pid {node_proc.pid}); replaying {sample.bag} at {rate:g}x",
              file=stream, flush=True)

        replay_cmd = [sys.executable, "-m", "mapval_ros", "replay", str(sample.bag), "--rate", str(rate),
                      "--topics", *replayed_topics(plan), "--wait-for-subscribers", "1",
                      "--wait-timeout", str(discovery_timeout)]
        replay_proc = subprocess.Popen(replay_cmd, stdout=replay_log.open("w"), stderr=subprocess.STDOUT, env=env)
        frames: dict[str, dict] = {}
        state: dict = {"replay_done": math.inf, "active": {}}

        def on_array(array) -> None:
            for status in array.status:
                if status.name != VALIDATION:
                    continue
                got = values_of(status)
                level = level_of(status.level)
                # A frame's status; the 1 Hz STALE republish repeats the last frame's values under a wall-clock stamp.
                if level is not Level.STALE and "frames_processed" in got and "latency_ms" in got:
                    stamp = _stamp_key(array.header.stamp)
                    frame = plan.frame_of(stamp)
                    frames[stamp] = {
                        "frame": frame, "stamp": stamp, "level": level.name, "message": status.message,
                        **{k: float(got[k]) for k in ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2") if k in got}}
                    summary.frames_processed = int(got["frames_processed"])
                    summary.frames_validated = int(got["frames_validated"])
                    summary.frames_dropped = int(got["frames_dropped"])
                    summary.alarms_raised = int(got.get("alarms_raised", summary.alarms_raised))
                    if "ios" in got:  # a validated frame: the alarms it lists against the last validated one's
                        active = active_alarms(status.message)
                        for meaning, part in active.items():
                            before = state["active"].get(meaning)
                            # new, or now at the lower (ERROR) threshold: raised; back at WARN's is ERROR clearing
                            if before is None or float(part["threshold"]) < float(before["threshold"]):
                                summary.raised.append({"alarm": meaning, "metric": part["label"], "frame": frame,
                                                       "stamp": stamp, "message": part["text"]})
                        for meaning in [m for m in state["active"] if m not in active]:
                            summary.alarms_cleared += 1
                            summary.cleared.append({"alarm": meaning, "frame": frame, "stamp": stamp})
                        state["active"] = active

        def finished() -> bool:
            if replay_proc.poll() is not None and math.isinf(state["replay_done"]):
                state["replay_done"] = time.monotonic()
            if node_proc.poll() is not None:
                return True
            accounted = summary.frames_processed + summary.frames_dropped >= summary.frames_in_bag
            return not math.isinf(state["replay_done"]) and (accounted or time.monotonic() - state["replay_done"] > 10)

        run_monitor(node, "/diagnostics", prefix="mapval_validator", stream=stream, on_array=on_array,
                    stop=finished)
        # the overlays of the last frame may still be on their way
        for _ in range(10):
            rclpy.spin_once(node, timeout_sec=0.05)
        summary.overlays_written = written["n"]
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
    summary.frames = sorted(frames.values(), key=lambda f: f["stamp"])
    for key in ("ios", "iom", "dice"):
        numbers = [f[key] for f in summary.frames if key in f and math.isfinite(f[key])]
        setattr(summary, f"mean_{key}", float(np.mean(numbers)) if numbers else math.nan)
    (out / "summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
    return summary
