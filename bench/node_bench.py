"""Validator node speed and memory, end to end between processes, against a node that does nothing.

Two nodes run in their own processes: the validator (``mapval node``) and
``bench/noop_node.py``, which only answers each frame (same inputs, same QoS).
This process publishes 2048×1024 mono8 labelIds frames with camera_info, fix and
heading stamped like the frame, at a fixed rate, in two patterns:

- ``drive``: the vehicle drives a straight line east from the map's centre and
  back, at 15 m/s, a new pose every frame; the next tile is cut ahead as it goes;
- ``replay``: places hundreds of metres apart, one per frame, as consecutive
  Cityscapes frames are; the validator's tile radius is set (at most the default
  400 m) so that no two consecutive places share a tile: every frame needs its own.

Each pattern and rate runs in rounds that alternate between the no-op node and
the validator (same publisher, same transport, same machine load), so the
difference of their latencies is the validator's own cost. Latency is from just
before ``publish`` of the segmentation to the arrival of the DiagnosticArray
stamped with that frame, both on this process's monotonic clock. CPU per frame
(also by thread: executor, Fast DDS, the others) and RSS are read from each
node's /proc entries. The frames are ray-cast over the map at 1024×512 and
upsampled; the drive shows one frame's labels at every pose (what the labels show
changes only whether the node names the roads: on a frame below a warn
threshold, as most of the drive's are).

    python bench/node_bench.py                      # both patterns, 10 and 30 Hz, 60 s each, then a 600 s soak
    python bench/node_bench.py --seconds 30 --rates 30 --soak 0
    python bench/node_bench.py --map ../shared/data/osm/berlin-miraustr.osm.pbf   # a real city, 400 m tiles
    python bench/node_bench.py --default-transport  # Fast DDS defaults (512 KiB segment) for every process
    python bench/node_bench.py --best-effort        # best-effort publishers and subscriptions
    python bench/node_bench.py --rates 30 --patterns drive --seconds 30 --soak 3600   # the 1 h soak: unloaded machine

Figures go to stdout (and, with --json, to a file). Without --map it runs on the generated town.
"""

from __future__ import annotations

import argparse
import array
import json
import math
import os
import shutil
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

from transport_bench import FASTDDS_DEFAULTS, bench_env  # noqa: E402  (beside this script)

from mapval_ros.node.transport import PROFILES_VARIABLE, use_shipped_profile  # noqa: E402
from mapval_ros.runtime.settings import NODE_NAME, SPEC_BY_NAME  # noqa: E402
from mapval_ros.runtime.status import VALIDATION_TASK, status_name  # noqa: E402
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")
VALIDATION = status_name(NODE_NAME, VALIDATION_TASK)
NOOP_ANSWER = "mapval_noop: answer"
CALIBRATION = EXAMPLE_CALIBRATION["intrinsic"]
EXTRINSIC = {k: v for k, v in EXAMPLE_CALIBRATION["extrinsic"].items() if k != "baseline"}
DEFAULT_TILE_RADIUS_M = 400.0
VIEW_RADIUS_M = math.hypot(40.0, 18.0)
DRIVE_SPEED_MPS = 15.0
#: The node's coverage_radius_m here: the drive's line and the replay's places cross blocks up to 49 m from a road
#: (as in test/node/test_node_drive.py), and at the default 15 m most of their frames would not be judged, so the
#: bench would time the coverage check instead of the validation.
COVERAGE_RADIUS_M = 50.0
#: The alarms' warn and error thresholds: at 0 no frame is below warn, so no roads are named (``--no-naming``).
THRESHOLDS = tuple(name for name in SPEC_BY_NAME if name.startswith("alarms.") and name.endswith(("_warn", "_error")))
#: The soak's targets are over its first and last 5 minutes (RSS growth after the first, p99 of the last).
SOAK_WINDOW_S = 300.0


def proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def proc_thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds of the process's threads by kind: the main thread (the executor), Fast DDS's (``dds.*``), the
    others (the validator's worker and tile holder)."""
    out = {"executor": 0.0, "dds": 0.0, "other": 0.0}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        name, fields = stat[stat.index("(") + 1 : stat.rindex(")")], stat.rsplit(")", 1)[1].split()
        kind = "executor" if task.name == str(pid) else "dds" if name.startswith("dds.") else "other"
        out[kind] += (int(fields[11]) + int(fields[12])) / CLK_TCK
    return out


def proc_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def make_frames(work: Path, count: int, map_path: Path | None) -> tuple[Path, list, list[np.ndarray], object]:
    """The map, ``count`` poses on its roads and their ray-cast labels (rendered at 1024×512, scaled to 2048×1024)."""
    from mapval_ros.geo import GeoPose, box_circle, box_size_m
    from mapval_ros.map import open_map
    from mapval_ros.synth.generate import sample_poses
    from mapval_ros.synth.raycast import render
    from mapval_ros.synth.town import write_town
    from mapval_ros.synth.world import GroundRaster, place_parked_cars
    from mapval_ros.validation.camera import CameraModel

    map_file = map_path or write_town(work / "town.osm")
    source = open_map(map_file)
    lat0, lon0, half_diagonal = box_circle(source.bbox)
    half_width = 0.5 * box_size_m(source.bbox)[0]
    tile = source.tile(lat0, lon0, min(half_diagonal + 100.0, 1500.0))
    camera = CameraModel.from_json({"extrinsic": EXTRINSIC, "intrinsic": CALIBRATION}).scaled(1024, 512)
    rng = np.random.default_rng(1)
    poses, labels = [], []
    for pose, _ in sample_poses(tile, count, rng):
        frame = render(camera, GroundRaster(tile, pose.x, pose.y), place_parked_cars(tile, pose, rng), pose, rng)
        lat, lon = tile.frame.to_geodetic(pose.x, pose.y)
        poses.append(GeoPose(float(lat), float(lon), pose.yaw))
        labels.append(cv2.resize(frame.labels, (2048, 1024), interpolation=cv2.INTER_NEAREST))
    return Path(map_file), poses, labels, (tile.frame, half_width)


def drive_poses(frame, half_width_m: float, rate_hz: float, count: int) -> list:
    """A straight drive at DRIVE_SPEED_MPS from the map's centre east, back west and east again, turning
    100 m inside the map's edge (at most 1 km out)."""
    from mapval_ros.geo import GeoPose

    reach = min(max(half_width_m - 100.0, 50.0), 1000.0)
    step = DRIVE_SPEED_MPS / rate_hz
    poses = []
    for i in range(count):
        phase = (i * step / reach) % 4.0  # 0 → 1 (east) → 0 → -1 (west) → 0
        x, yaw = (phase, 0.0) if phase < 1.0 else (2.0 - phase, math.pi) if phase < 3.0 else (phase - 4.0, 0.0)
        lat, lon = frame.to_geodetic(reach * x, 0.0)
        poses.append(GeoPose(float(lat), float(lon), yaw))
    return poses


def replay_order(poses: list) -> tuple[list[int], float]:
    """An order of the places (best of some thousand shuffles) whose shortest step, last to first too, is longest."""
    from mapval_ros.geo import ground_distance_m

    apart = np.array([[ground_distance_m(a.lat, a.lon, b.lat, b.lon) for b in poses] for a in poses])
    rng = np.random.default_rng(0)
    best = max((rng.permutation(len(poses)) for _ in range(3000)), key=lambda p: apart[p, np.roll(p, -1)].min())
    return [int(i) for i in best], float(apart[best, np.roll(best, -1)].min())


class Target:
    """One node under test: its topics, the status name that answers a frame, and its process."""

    def __init__(self, name: str, prefix: str, answer: str) -> None:
        self.name, self.prefix, self.answer = name, prefix, answer
        self.proc: subprocess.Popen | None = None

    def remaps(self) -> list[str]:
        return [
            arg
            for key in ("segmentation", "camera_info", "fix", "heading")
            for arg in ("-r", f"{key}:={self.prefix}/{key}")
        ]


class Bench:
    def __init__(self, targets: list[Target], overlays: bool, best_effort: bool) -> None:
        import rclpy
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix, NavSatStatus

        self.rclpy, self.Time, self.Image, self.Imu, self.NavSatFix = rclpy, Time, Image, Imu, NavSatFix
        self.NavSatStatus = NavSatStatus
        rclpy.init()
        self.node = rclpy.create_node("mapval_bench")
        qos = QoSProfile(
            depth=5, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
        )
        self.pubs = {
            t.name: {
                key: self.node.create_publisher(kind, f"{t.prefix}/{key}", qos)
                for key, kind in (
                    ("segmentation", Image),
                    ("camera_info", CameraInfo),
                    ("fix", NavSatFix),
                    ("heading", Imu),
                )
            }
            for t in targets
        }
        self.answers = {t.answer: t.name for t in targets}
        self.info = CameraInfo(width=2048, height=1024)
        c = CALIBRATION
        self.info.k = [c["fx"], 0.0, c["u0"], 0.0, c["fy"], c["v0"], 0.0, 0.0, 1.0]
        self.sent: dict[tuple[str, int, int], float] = {}
        self.latency_ms: dict[tuple[str, int, int], float] = {}
        self.values: dict[tuple[str, int, int], dict[str, str]] = {}
        self.lock = threading.Lock()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, QoSProfile(depth=100))
        self.overlay_count = 0
        if overlays:
            for topic in (f"/{NODE_NAME}/overlay", f"/{NODE_NAME}/overlay_camera"):
                self.node.create_subscription(Image, topic, self._on_overlay, QoSProfile(depth=2))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def _on_overlay(self, msg) -> None:
        self.overlay_count += 1

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        for status in msg.status:
            target = self.answers.get(status.name)
            if target is None:
                continue
            key = (target, msg.header.stamp.sec, msg.header.stamp.nanosec)
            with self.lock:
                if key in self.sent and key not in self.latency_ms:
                    self.latency_ms[key] = 1e3 * (now - self.sent[key])
                    self.values[key] = {kv.key: kv.value for kv in status.values}

    def wait_for(self, target: Target, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not all(p.get_subscription_count() > 0 for p in self.pubs[target.name].values()):
            if time.monotonic() > deadline or target.proc.poll() is not None:
                raise RuntimeError(f"the {target.name} node did not subscribe in time")
            time.sleep(0.05)

    def image_msgs(self, labels: list[np.ndarray]) -> list:
        msgs = []
        for image in labels:
            msg = self.Image(height=image.shape[0], width=image.shape[1], encoding="mono8", step=image.shape[1])
            msg.header.frame_id = "camera"
            msg.data = array.array("B", image.tobytes())
            msgs.append(msg)
        return msgs

    def publish(self, target: Target, stamp: float, image, pose) -> tuple[str, int, int]:
        from mapval_ros.geo import yaw_to_quaternion

        pubs = self.pubs[target.name]
        sec = int(stamp)
        t = self.Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9)))
        fix = self.NavSatFix(latitude=pose.lat, longitude=pose.lon)
        fix.header.stamp = t
        fix.status.status = self.NavSatStatus.STATUS_FIX
        heading = self.Imu()
        heading.header.stamp = t
        heading.orientation.x, heading.orientation.y, heading.orientation.z, heading.orientation.w = yaw_to_quaternion(
            pose.yaw
        )
        self.info.header.stamp = t
        pubs["fix"].publish(fix)
        pubs["heading"].publish(heading)
        pubs["camera_info"].publish(self.info)
        image.header.stamp = t
        key = (target.name, t.sec, t.nanosec)
        with self.lock:
            self.sent[key] = time.monotonic()
        pubs["segmentation"].publish(image)
        return key

    def run(
        self,
        target: Target,
        rate_hz: float,
        seconds: float,
        frames: list,
        stamp0: float,
        sample_rss: list | None = None,
    ) -> dict:
        """Publish ``frames`` ((image, pose), cycled) at ``rate_hz`` for ``seconds``; the raw figures of the run."""
        n = int(round(rate_hz * seconds))
        keys = []
        cpu0, threads0 = proc_cpu_s(target.proc.pid), proc_thread_cpu_s(target.proc.pid)
        start = time.monotonic()
        pause = threading.Event()
        next_rss = start
        for i in range(n):
            delay = start + i / rate_hz - time.monotonic()
            if delay > 0:
                pause.wait(delay)
            image, pose = frames[i % len(frames)]
            keys.append(self.publish(target, stamp0 + i / rate_hz, image, pose))
            if sample_rss is not None and time.monotonic() >= next_rss:
                sample_rss.append((time.monotonic() - start, proc_rss_mb(target.proc.pid)))
                next_rss += 5.0
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            with self.lock:
                if all(k in self.latency_ms for k in keys[-3:]):
                    break
            time.sleep(0.01)
        cpu = proc_cpu_s(target.proc.pid) - cpu0
        threads = {k: v - threads0[k] for k, v in proc_thread_cpu_s(target.proc.pid).items()}
        elapsed = time.monotonic() - start
        with self.lock:
            latency = [self.latency_ms[k] for k in keys if k in self.latency_ms]
            answered = [self.values[k] for k in keys if k in self.values]
        return {
            "sent": n,
            "latency_ms": latency,
            "validated": sum("ios" in v for v in answered),
            "named": sum("worst_fn_way" in v for v in answered),
            "cpu_s": cpu,
            "thread_cpu_s": threads,
            "elapsed_s": elapsed,
            "last": answered[-1] if answered else {},
            "rss_mb": proc_rss_mb(target.proc.pid),
        }

    def close(self) -> None:
        from mapval_ros.node.teardown import shut_down

        self.executor.shutdown()
        self.spinner.join(timeout=5.0)
        shut_down(self.node)


def summary(runs: list[dict], target: Target) -> dict:
    """Figures over the rounds of one target: latency percentiles, answers, drops, CPU."""
    latency = np.array([v for r in runs for v in r["latency_ms"]])
    sent = sum(r["sent"] for r in runs)
    out = {
        "frames_sent": sent,
        "frames_answered": len(latency),
        "latency_p50_ms": float(np.percentile(latency, 50)) if len(latency) else math.nan,
        "latency_p99_ms": float(np.percentile(latency, 99)) if len(latency) else math.nan,
        "latency_max_ms": float(latency.max()) if len(latency) else math.nan,
        "cpu_ms_per_frame": 1e3 * sum(r["cpu_s"] for r in runs) / sent,
        # a node that falls behind under load drops frames unprocessed: per frame answered, its work is compared
        "cpu_ms_per_answer": 1e3 * sum(r["cpu_s"] for r in runs) / max(len(latency), 1),
        "cpu_percent": 100.0 * sum(r["cpu_s"] for r in runs) / sum(r["elapsed_s"] for r in runs),
        "cpu_ms_per_frame_by_thread": {
            kind: 1e3 * sum(r["thread_cpu_s"][kind] for r in runs) / sent for kind in runs[0]["thread_cpu_s"]
        },
        "rss_mb": runs[-1]["rss_mb"],
    }
    if target.answer == VALIDATION:
        last = runs[-1]["last"]
        out.update(
            {
                "frames_validated": sum(r["validated"] for r in runs),
                "frames_with_roads_named": sum(r["named"] for r in runs),
                "node_frames_dropped_total": int(last.get("frames_dropped", -1)),
                "node_tile_waits_total": int(last.get("tile_waits", -1)),
                "node_pose_waits_total": int(last.get("pose_waits", -1)),
                "node_processing_ms_last": float(last.get("processing_ms", "nan")),
            }
        )
    return out


def start(target: Target, args: list[str], env: dict, log: Path) -> None:
    """``args`` (a script or module and its arguments, ending in ``--ros-args ...``) with the target's remaps."""
    target.proc = subprocess.Popen(
        [sys.executable, *args, *target.remaps()], stdout=log.open("w"), stderr=subprocess.STDOUT, env=env
    )


def stop(target: Target) -> None:
    if target.proc is not None and target.proc.poll() is None:
        target.proc.send_signal(2)
        target.proc.wait(timeout=20)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds per pattern, rate and node (default 60)")
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 30.0])
    parser.add_argument("--patterns", nargs="+", choices=("drive", "replay"), default=["drive", "replay"])
    parser.add_argument("--rounds", type=int, default=3, help="alternations between the no-op and the validator")
    parser.add_argument("--places", type=int, default=8, help="places of the replay pattern (default 8)")
    parser.add_argument("--map", type=Path, help="OSM map or road index (default: the generated town)")
    parser.add_argument(
        "--soak",
        type=float,
        default=600.0,
        help="seconds of the RSS loop (drive, highest rate) after the patterns (0: none)",
    )
    parser.add_argument("--overlays", action="store_true", help="also subscribe to both overlays")
    parser.add_argument(
        "--default-transport",
        action="store_true",
        help="Fast DDS's defaults instead of config/fastdds_localhost.xml, for every process",
    )
    parser.add_argument("--best-effort", action="store_true", help="best-effort publishers and node subscriptions")
    parser.add_argument(
        "--no-naming",
        action="store_true",
        help="the validator's warn and error thresholds 0: no frame is below warn, so no roads are named (a drive the "
        "map agrees with; the drive's frames are otherwise nearly all below warn)",
    )
    parser.add_argument("--json", type=Path, help="write the figures here too")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="node_bench_"))
    env = bench_env()
    if args.default_transport:
        (work / "fastdds_defaults.xml").write_text(FASTDDS_DEFAULTS)
        env[PROFILES_VARIABLE] = str(work / "fastdds_defaults.xml")
    profile = use_shipped_profile(env)
    os.environ.clear()
    os.environ.update(env)

    map_file, places, labels, (frame, half_width) = make_frames(work, args.places, args.map)
    order, shortest_jump = replay_order(places)
    # every replay frame needs its own tile: consecutive places farther apart than a tile serves
    replay_tile = min(DEFAULT_TILE_RADIUS_M, shortest_jump + VIEW_RADIUS_M - 5.0)
    qos = "best_effort" if args.best_effort else "reliable"
    results: dict = {
        "transport": profile,
        "qos": qos,
        "map": str(map_file),
        "overlays_subscribed": args.overlays,
        "roads_named": not args.no_naming,
        "image": "2048x1024 mono8",
        "load_before": os.getloadavg(),
        "patterns": {},
    }
    validator, noop = Target("validator", "/bench/validator", VALIDATION), Target("noop", "/bench/noop", NOOP_ANSWER)
    start(
        noop,
        [str(ROOT / "bench" / "noop_node.py"), "--ros-args", "-p", f"qos.reliability:={qos}"],
        env,
        work / "noop.log",
    )
    bench = Bench([validator, noop], args.overlays, args.best_effort)
    stamp = 1_700_000_000.0
    try:
        bench.wait_for(noop)
        images = bench.image_msgs(labels)
        for pattern in args.patterns:
            tile_radius = DEFAULT_TILE_RADIUS_M if pattern == "drive" else replay_tile
            node_args = [
                "-m",
                "mapval_ros",
                "node",
                "--map",
                str(map_file),
                "--ros-args",
                "-p",
                f"qos.reliability:={qos}",
                "-p",
                f"tile_radius_m:={tile_radius}",
                "-p",
                f"coverage_radius_m:={COVERAGE_RADIUS_M}",
                "-p",
                f"tile_prefetch_m:={min(150.0, tile_radius - VIEW_RADIUS_M - 1.0)}",
            ]
            if args.no_naming:
                for name in THRESHOLDS:
                    node_args += ["-p", f"{name}:=0.0"]
            start(validator, node_args, env, work / f"node_{pattern}.log")
            bench.wait_for(validator)
            for rate in args.rates:
                n = int(round(rate * args.seconds / args.rounds))
                if pattern == "drive":  # each round drives on; the no-op and the validator see the same poses
                    drive = drive_poses(frame, half_width, rate, n * args.rounds)
                    rounds = [[(images[0], pose) for pose in drive[k * n : (k + 1) * n]] for k in range(args.rounds)]
                else:
                    rounds = [[(images[i], places[i]) for i in order]] * args.rounds
                for target in (noop, validator):  # warm-up: tiles, validator tables, allocator pools
                    bench.run(target, rate, 5.0, rounds[0], stamp)
                    stamp += 20.0
                runs: dict[str, list] = {"noop": [], "validator": []}
                for frames in rounds:
                    for target in (noop, validator):
                        runs[target.name].append(bench.run(target, rate, args.seconds / args.rounds, frames, stamp))
                        stamp += args.seconds + 20.0
                figures = {
                    "rate_hz": rate,
                    "tile_radius_m": tile_radius,
                    "load": os.getloadavg(),
                    "noop": summary(runs["noop"], noop),
                    "validator": summary(runs["validator"], validator),
                }
                figures["p50_over_noop_ms"] = figures["validator"]["latency_p50_ms"] - figures["noop"]["latency_p50_ms"]
                results["patterns"].setdefault(pattern, []).append(figures)
                print(json.dumps({"pattern": pattern, **figures}), flush=True)
            if args.soak > 0 and pattern == "drive":
                rate = max(args.rates)
                n = int(round(rate * args.soak))
                frames = [(images[0], pose) for pose in drive_poses(frame, half_width, rate, n)]
                rss: list = []
                soak = bench.run(validator, rate, args.soak, frames, stamp, sample_rss=rss)
                stamp += args.soak + 20.0
                # The targets' windows: growth after the first 5 min, p99 of the last 5 min against the first
                # (a quarter of the soak each when it is shorter than 20 min).
                window_s = min(SOAK_WINDOW_S, args.soak / 4)
                first = next(v for t, v in rss if t >= window_s)
                latency, per_window = soak["latency_ms"], int(round(window_s * rate))
                figures = {
                    **summary([soak], validator),
                    "seconds": args.soak,
                    "window_s": window_s,
                    "rss_start_mb": first,
                    "rss_end_mb": rss[-1][1],
                    "rss_max_mb": max(v for _, v in rss),
                    "rss_growth_percent": 100.0 * (rss[-1][1] / first - 1.0),
                    "p99_first_window_ms": float(np.percentile(latency[:per_window], 99)),
                    "p99_last_window_ms": float(np.percentile(latency[-per_window:], 99)),
                }
                results["soak"] = {**figures, "rss_samples": rss}
                print(json.dumps({"soak": figures}), flush=True)
            stop(validator)
    finally:  # the nodes leave first, this observer last (node/teardown.py: Fast DDS can deadlock otherwise)
        stop(validator)
        stop(noop)
        bench.close()
        shutil.rmtree(work, ignore_errors=True)
    results["load_after"] = os.getloadavg()
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
