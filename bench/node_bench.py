"""Validator node speed and memory, end to end between processes.

The node runs as ``mapval node`` in its own process; this process publishes
2048×1024 mono8 labelIds frames (with camera_info, fix and heading stamped like
the frame) at a fixed rate and receives /diagnostics. Latency is from just
before ``publish`` of the segmentation to the arrival of the DiagnosticArray
stamped with that frame, both on this process's monotonic clock. CPU per frame
and RSS are read from the node's /proc entries.

    python bench/node_bench.py                      # 10 Hz and 30 Hz, 60 s each, then a 600 s soak at 30 Hz
    python bench/node_bench.py --seconds 20 --soak 120
    python bench/node_bench.py --default-transport  # without the shipped Fast DDS profile
    python bench/node_bench.py --best-effort        # best-effort publishers and subscriptions

Figures go to stdout (and, with --json, to a file). Runs on the synthetic town.
"""
from __future__ import annotations

import argparse
import array
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mapval_ros.resources import config_path  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")
VALIDATION = "mapval_validator: road validation"
CALIBRATION = {"fx": 2262.52, "fy": 2265.3017905988554, "u0": 1096.98, "v0": 513.137}
EXTRINSIC = {"x": 1.7, "y": 0.1, "z": 1.22, "roll": 0.0, "pitch": 0.038, "yaw": -0.0195}


def proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def proc_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def make_frames(work: Path, count: int) -> tuple[Path, list, list[np.ndarray]]:
    """The town map, poses on its roads, and ray-cast labels (rendered at 1024×512, upsampled to 2048×1024)."""
    from mapval_ros.camera import CameraModel
    from mapval_ros.geo import GeoPose
    from mapval_ros.map import open_map
    from mapval_ros.synth.generate import sample_poses
    from mapval_ros.synth.scene import GroundRaster, place_parked_cars, render
    from mapval_ros.synth.town import write_town

    map_file = write_town(work / "town.osm")
    source = open_map(map_file)
    min_lon, min_lat, max_lon, max_lat = source.bbox
    tile = source.tile(0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon), 800.0)
    camera = CameraModel.from_json({"extrinsic": EXTRINSIC, "intrinsic": CALIBRATION}).scaled(1024, 512)
    rng = np.random.default_rng(1)
    poses, labels = [], []
    for pose, _ in sample_poses(tile, count, rng):
        frame = render(camera, GroundRaster(tile, pose.x, pose.y), place_parked_cars(tile, pose, rng), pose, rng)
        lat, lon = tile.frame.to_geodetic(pose.x, pose.y)
        poses.append(GeoPose(float(lat), float(lon), pose.yaw))
        labels.append(cv2.resize(frame.labels, (2048, 1024), interpolation=cv2.INTER_NEAREST))
    return map_file, poses, labels


class Bench:
    def __init__(self, node_pid: int, overlays: bool, best_effort: bool) -> None:
        import rclpy
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix, NavSatStatus

        self.rclpy, self.Time, self.Image, self.Imu, self.NavSatFix = rclpy, Time, Image, Imu, NavSatFix
        self.NavSatStatus = NavSatStatus
        self.pid = node_pid
        rclpy.init()
        self.node = rclpy.create_node("mapval_bench")
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE)
        self.pub_seg = self.node.create_publisher(Image, "/bench/segmentation", qos)
        self.pub_info = self.node.create_publisher(CameraInfo, "/bench/camera_info", qos)
        self.pub_fix = self.node.create_publisher(NavSatFix, "/bench/fix", qos)
        self.pub_heading = self.node.create_publisher(Imu, "/bench/heading", qos)
        self.info = CameraInfo(width=2048, height=1024)
        c = CALIBRATION
        self.info.k = [c["fx"], 0.0, c["u0"], 0.0, c["fy"], c["v0"], 0.0, 0.0, 1.0]
        self.sent: dict[tuple[int, int], float] = {}
        self.latency_ms: dict[tuple[int, int], float] = {}
        self.last_values: dict[str, str] = {}
        self.lock = threading.Lock()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, QoSProfile(depth=100))
        self.overlay_count = 0
        if overlays:
            for topic in ("/mapval_validator/overlay", "/mapval_validator/overlay_camera"):
                self.node.create_subscription(Image, topic, self._on_overlay, QoSProfile(depth=2))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def _on_overlay(self, msg) -> None:
        self.overlay_count += 1

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        for status in msg.status:
            if status.name == VALIDATION:
                with self.lock:
                    if key in self.sent and key not in self.latency_ms:
                        self.latency_ms[key] = 1e3 * (now - self.sent[key])
                        values = {kv.key: kv.value for kv in status.values}
                        if "ios" in values:
                            self.last_values = values

    def wait_for_node(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        pubs = [self.pub_seg, self.pub_info, self.pub_fix, self.pub_heading]
        while not all(p.get_subscription_count() > 0 for p in pubs):
            if time.monotonic() > deadline:
                raise RuntimeError("the node did not subscribe in time")
            time.sleep(0.05)

    def image_msgs(self, labels: list[np.ndarray]) -> list:
        msgs = []
        for image in labels:
            msg = self.Image(height=image.shape[0], width=image.shape[1], encoding="mono8", step=image.shape[1])
            msg.header.frame_id = "camera"
            msg.data = array.array("B", image.tobytes())
            msgs.append(msg)
        return msgs

    def publish(self, stamp: float, image, pose) -> tuple[int, int]:
        from mapval_ros.geo import yaw_to_quaternion

        sec = int(stamp)
        t = self.Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9)))
        fix = self.NavSatFix(latitude=pose.lat, longitude=pose.lon)
        fix.header.stamp = t
        fix.status.status = self.NavSatStatus.STATUS_FIX
        heading = self.Imu()
        heading.header.stamp = t
        heading.orientation.x, heading.orientation.y, heading.orientation.z, heading.orientation.w = \
            yaw_to_quaternion(pose.yaw)
        self.info.header.stamp = t
        self.pub_fix.publish(fix)
        self.pub_heading.publish(heading)
        self.pub_info.publish(self.info)
        image.header.stamp = t
        key = (t.sec, t.nanosec)
        with self.lock:
            self.sent[key] = time.monotonic()
        self.pub_seg.publish(image)
        return key

    def run(self, rate_hz: float, seconds: float, images: list, poses: list, stamp0: float,
            sample_rss: list | None = None) -> dict:
        n = int(round(rate_hz * seconds))
        keys = []
        cpu0 = proc_cpu_s(self.pid)
        start = time.monotonic()
        pause = threading.Event()
        next_rss = start
        for i in range(n):
            target = start + i / rate_hz
            delay = target - time.monotonic()
            if delay > 0:
                pause.wait(delay)
            k = i % len(images)
            keys.append(self.publish(stamp0 + i / rate_hz, images[k], poses[k]))
            if sample_rss is not None and time.monotonic() >= next_rss:
                sample_rss.append((time.monotonic() - start, proc_rss_mb(self.pid)))
                next_rss += 5.0
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            with self.lock:
                if all(k in self.latency_ms for k in keys[-3:]):
                    break
            time.sleep(0.01)
        cpu = proc_cpu_s(self.pid) - cpu0
        elapsed = time.monotonic() - start
        with self.lock:
            lat = np.array([self.latency_ms[k] for k in keys if k in self.latency_ms])
            values = dict(self.last_values)
        answered = len(lat)
        return {
            "rate_hz": rate_hz, "frames_sent": n, "frames_answered": answered, "frames_unanswered": n - answered,
            "achieved_rate_hz": n / elapsed,
            "latency_p50_ms": float(np.percentile(lat, 50)) if answered else math.nan,
            "latency_p99_ms": float(np.percentile(lat, 99)) if answered else math.nan,
            "latency_max_ms": float(lat.max()) if answered else math.nan,
            "cpu_ms_per_frame": 1e3 * cpu / n, "node_cpu_percent": 100.0 * cpu / elapsed,
            "node_frames_dropped_total": int(values.get("frames_dropped", -1)),
            "node_processing_ms_last": float(values.get("processing_ms", "nan")),
            "node_validate_ms_last": float(values.get("validate_ms", "nan")),
            "rss_mb": proc_rss_mb(self.pid),
        }

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds per rate (default 60)")
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 30.0])
    parser.add_argument("--soak", type=float, default=600.0, help="seconds of the RSS loop at the highest rate (0: none)")
    parser.add_argument("--overlays", action="store_true", help="also subscribe to both overlays")
    parser.add_argument("--default-transport", action="store_true", help="do not use config/fastdds_localhost.xml")
    parser.add_argument("--best-effort", action="store_true", help="best-effort publishers and node subscriptions")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    args = parser.parse_args()

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    if args.default_transport:
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    else:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_path("fastdds_localhost.xml"))
    os.environ.clear()
    os.environ.update(env)

    work = Path(tempfile.mkdtemp(prefix="node_bench_"))
    map_file, poses, labels = make_frames(work, 4)
    log = (work / "node.log").open("w")
    node = subprocess.Popen([sys.executable, "-m", "mapval_ros", "node", "--map", str(map_file), "--ros-args",
                             "-r", "segmentation:=/bench/segmentation", "-r", "camera_info:=/bench/camera_info",
                             "-r", "fix:=/bench/fix", "-r", "heading:=/bench/heading",
                             "-p", f"qos.reliability:={'best_effort' if args.best_effort else 'reliable'}"],
                            stdout=log, stderr=subprocess.STDOUT, env=env)
    results: dict = {"transport": "default" if args.default_transport else "fastdds_localhost.xml (16 MiB SHM)",
                     "qos": "best_effort" if args.best_effort else "reliable",
                     "overlays_subscribed": args.overlays, "image": "2048x1024 mono8", "runs": []}
    bench = Bench(node.pid, args.overlays, args.best_effort)
    try:
        bench.wait_for_node()
        images = bench.image_msgs(labels)
        stamp = 1_700_000_000.0
        bench.run(10.0, 3.0, images, poses, stamp)  # warm-up: tile load, validator tables
        stamp += 10.0
        for rate in args.rates:
            result = bench.run(rate, args.seconds, images, poses, stamp)
            stamp += args.seconds + 10.0
            results["runs"].append(result)
            print(json.dumps(result), flush=True)
        if args.soak > 0:
            rss: list = []
            soak = bench.run(max(args.rates), args.soak, images, poses, stamp, sample_rss=rss)
            first = next(v for t, v in rss if t >= min(30.0, args.soak / 4))
            soak.update({"seconds": args.soak, "rss_start_mb": first, "rss_end_mb": rss[-1][1],
                         "rss_max_mb": max(v for _, v in rss), "rss_growth_percent": 100.0 * (rss[-1][1] / first - 1.0),
                         "rss_samples": rss})
            results["soak"] = soak
            print(json.dumps({k: v for k, v in soak.items() if k != "rss_samples"}), flush=True)
    finally:
        bench.close()
        node.send_signal(2)
        node.wait(timeout=20)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
