"""``mapval demo``: the validator node and the replayer as separate processes, watched like a user would.

The demo finds the sample bag (``bags/`` in the source tree, or one given), or
generates one on the spot from the synthetic town (``mapval synth`` then
``mapval convert``), then:

1. starts ``mapval node`` (its own process) with the bag's ``mapval_params.yaml`` and
   remaps onto the bag's topics;
2. waits for the node to appear in the graph (discovery, with a timeout);
3. starts ``mapval replay`` (its own process) on the topics the node reads;
4. shows ``/diagnostics`` with the monitor and writes every overlay as a PNG;
5. when the replay is over and every frame is accounted for, stops the node with
   SIGINT (as Ctrl-C) and writes a summary (frames, alarms raised and cleared, mean metrics).

Every process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and, unless
the caller chose another, the shipped Fast DDS profile with a 16 MiB
shared-memory segment (README: images between processes).
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
import yaml

from ..alarms import Level, default_alarms
from ..errors import ConfigError, MapvalError
from ..node.teardown import shut_down
from ..node.transport import PROFILES_VARIABLE, use_shipped_profile

#: The topics of a converted bag the node reads, by the node's (remappable) input name.
BAG_TOPICS = {"camera_info": "/camera/camera_info", "fix": "/gps/fix", "heading": "/gps/heading"}
CAMERA_IMAGE_TOPIC = "/camera/image_raw"
SEGMENTATION_TOPICS = {"prediction": "/segmentation/prediction", "ground_truth": "/segmentation/ground_truth"}
VALIDATION = "mapval_validator: road validation"
#: What each alarm's message starts with ("false-positive road: IoS 0.78 < 0.85"): how a status names its alarms.
ALARM_MEANINGS = tuple(a.meaning for a in default_alarms())


class DemoError(MapvalError):
    """The demo could not run: no sample, a process that did not start or died."""


@dataclass(frozen=True)
class Sample:
    bag: Path
    map_file: Path
    params: Path | None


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
    alarm_messages: list[str] = field(default_factory=list)
    alarms_cleared: int = 0
    cleared_alarms: list[str] = field(default_factory=list)
    mean_ios: float = math.nan
    mean_iom: float = math.nan
    mean_dice: float = math.nan
    overlays_written: int = 0
    out: str = ""
    frames: list[dict] = field(default_factory=list)

    def lines(self) -> list[str]:
        alarms = f"{self.alarms_raised}" + (f" ({'; '.join(self.alarm_messages)})" if self.alarm_messages else "")
        return [
            f"mapval demo: {self.bag} against {self.map_file} ({self.segmentation_topic})",
            f"  frames: {self.frames_in_bag} in the bag, {self.frames_processed} processed, "
            f"{self.frames_validated} validated, {self.frames_dropped} dropped",
            f"  alarms raised: {alarms}",
            f"  alarms cleared: {self.alarms_cleared}"
            + (f" ({'; '.join(self.cleared_alarms)})" if self.cleared_alarms else ""),
            f"  mean IoS {self.mean_ios:.3f}  IoM {self.mean_iom:.3f}  dice {self.mean_dice:.3f}",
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
    if map_file is None:
        maps = [p for folder in (bag, bag.parent) for p in sorted(folder.iterdir())
                if p.is_file() and p.name.endswith((".osm", ".osm.pbf", ".sqlite"))]
        if not maps:
            raise DemoError(f"no map (.osm, .osm.pbf, .sqlite) in or beside {bag}; pass --map")
        map_file = maps[0]
    params = bag / "mapval_params.yaml"
    return Sample(bag, map_file, params if params.is_file() else None)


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
#: raise and clear a false-positive and a false-negative alarm.
SAMPLE_SYNTH = {"frames": 20, "size": (416, 208), "seed": 5, "errors": "none*2,fp:16x4*4,none*5,fn:16x3*4,none*5"}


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
    params = bag / "mapval_params.yaml"
    return Sample(bag, dataset / "town.osm", params if params.is_file() else None)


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


def active_alarms(message: str) -> set[str]:
    """The alarms a validation status reports as raised, by meaning: its message lists one
    ``"<meaning>: ..."`` part per raised alarm, joined by ``"; "`` (an OK frame's message names none)."""
    return {meaning for part in message.split("; ") for meaning in ALARM_MEANINGS if part.startswith(meaning + ":")}


def run_demo(sample: Sample, out: Path, segmentation: str = "prediction", rate: float = 1.0,
             stream: IO[str] | None = None, discovery_timeout: float = 30.0) -> DemoSummary:
    """Run node + replayer on ``sample``, show the monitor on ``stream``, write overlays and the summary to ``out``."""
    import cv2
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Image

    from ..node.diagnostics import values_of
    from .monitor import level_of, run_monitor

    stream = stream if stream is not None else sys.stdout
    if not (math.isfinite(rate) and rate > 0):
        raise ConfigError(f"--rate must be positive, got {rate}")
    seg_topic = SEGMENTATION_TOPICS[segmentation]
    counts = bag_message_counts(sample.bag)
    if seg_topic not in counts:
        raise DemoError(f"{sample.bag} has no {seg_topic} (topics: {', '.join(sorted(counts))})")
    summary = DemoSummary(str(sample.bag), str(sample.map_file), seg_topic, counts[seg_topic], out=str(out))
    overlays = out / "overlays"
    overlays.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", PROFILES_VARIABLE)})

    node_cmd = [sys.executable, "-m", "mapval_ros", "node", "--map", str(sample.map_file)]
    if sample.params is not None:
        node_cmd += ["--params-file", str(sample.params)]
    node_cmd += ["--ros-args", "-p", "overlay_max_hz:=0.0", "-r", f"segmentation:={seg_topic}"]  # every overlay written
    for name, topic in BAG_TOPICS.items():
        node_cmd += ["-r", f"{name}:={topic}"]
    replayed = [seg_topic, *BAG_TOPICS.values()]
    if CAMERA_IMAGE_TOPIC in counts:  # draw the camera overlay on the camera image
        node_cmd += ["-r", f"image:={CAMERA_IMAGE_TOPIC}", "-p", "camera_image:=true"]
        replayed.append(CAMERA_IMAGE_TOPIC)
    node_log = out / "node.log"
    replay_log = out / "replay.log"
    node_proc = subprocess.Popen(node_cmd, stdout=node_log.open("w"), stderr=subprocess.STDOUT, env=env)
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
            cv2.imwrite(str(overlays / f"{_stamp_key(msg.header.stamp)}_{kind}.png"), rgb[:, :, ::-1])
            written["n"] += 1

        node.create_subscription(Image, "/mapval_validator/overlay", lambda m: save("bev", m), QoSProfile(depth=10))
        node.create_subscription(Image, "/mapval_validator/overlay_camera", lambda m: save("camera", m),
                                 QoSProfile(depth=10))
        deadline = time.monotonic() + discovery_timeout
        while not (node.count_subscribers(seg_topic) > 0 and node.count_publishers("/diagnostics") > 0
                   and node.count_publishers("/mapval_validator/overlay") > 0):
            if node_proc.poll() is not None:
                raise DemoError(f"the validator node exited with code {node_proc.returncode}:\n{_tail(node_log)}")
            if time.monotonic() > deadline:
                raise DemoError(f"the validator node did not appear within {discovery_timeout:g} s:\n{_tail(node_log)}")
            rclpy.spin_once(node, timeout_sec=0.1)
        print(f"mapval demo: validator node up (pid {node_proc.pid}); replaying {sample.bag} at {rate:g}x",
              file=stream, flush=True)

        replay_cmd = [sys.executable, "-m", "mapval_ros", "replay", str(sample.bag), "--rate", str(rate),
                      "--topics", *replayed, "--wait-for-subscribers", "1",
                      "--wait-timeout", str(discovery_timeout)]
        replay_proc = subprocess.Popen(replay_cmd, stdout=replay_log.open("w"), stderr=subprocess.STDOUT, env=env)
        frames: dict[str, dict] = {}
        state = {"replay_done": math.inf, "active": set()}

        def on_array(array) -> None:
            for status in array.status:
                if status.name != VALIDATION:
                    continue
                got = values_of(status)
                level = level_of(status.level)
                # A frame's status; the 1 Hz STALE republish repeats the last frame's values under a wall-clock stamp.
                if level is not Level.STALE and "frames_processed" in got and "latency_ms" in got:
                    frames[_stamp_key(array.header.stamp)] = {
                        "stamp": _stamp_key(array.header.stamp), "level": level.name, "message": status.message,
                        **{k: float(got[k]) for k in ("ios", "iom", "dice", "fp_area_m2", "fn_area_m2") if k in got}}
                    summary.frames_processed = int(got["frames_processed"])
                    summary.frames_validated = int(got["frames_validated"])
                    summary.frames_dropped = int(got["frames_dropped"])
                    raised = int(got.get("alarms_raised", summary.alarms_raised))
                    if raised > summary.alarms_raised:
                        summary.alarm_messages.append(status.message)
                    summary.alarms_raised = raised
                    if "ios" in got:  # a validated frame: an alarm it no longer lists has cleared
                        active = active_alarms(status.message)
                        for meaning in sorted(state["active"] - active):
                            summary.alarms_cleared += 1
                            summary.cleared_alarms.append(f"{meaning} at {_stamp_key(array.header.stamp)}")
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
