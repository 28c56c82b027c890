"""The validator node's worker, one frame at a time in this process: its thread CPU per frame, and where it goes.

``node_bench.py`` measures the node between processes, where receiving the image (rclpy, Fast DDS) is most of the
CPU and the machine's load moves every figure. This script takes that away: a :class:`ValidatorNode` in this
process, its worker thread stopped, gets ``node_bench.py``'s drive (one frame's labels at a new pose every frame,
30 Hz stamps, fix and heading with each frame) through its own callbacks, and this thread runs the worker's
``_process`` on each frame, so ``time.thread_time`` around it is the worker's CPU for the frame: the labels'
check, the validation, naming the roads, both statuses and publishing the DiagnosticArray (to /diagnostics,
no subscriber). One image buffer serves every frame, so it is in the cache where a received one is not: the labels'
check costs more in the node than here. Run it from two checkouts alternating to compare them.

    python bench/worker_profile.py --frames 600                # thread CPU per frame, p50 / mean / p90
    python bench/worker_profile.py --frames 600 --profile 25   # and cProfile's top 25 by own and by total time
    python bench/worker_profile.py --frames 600 --no-naming    # thresholds 0: the roads are never named
    python bench/worker_profile.py --frames 600 --cold         # the caches evicted between frames, as in the node
"""

from __future__ import annotations

import argparse
import array
import cProfile
import gc
import json
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from node_bench import (  # noqa: E402
    CALIBRATION,
    COVERAGE_RADIUS_M,
    DEFAULT_TILE_RADIUS_M,
    THRESHOLDS,
    drive_poses,
    make_frames,
)
from transport_bench import bench_env  # noqa: E402

RATE_HZ = 30.0
WARM_UP = 60


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=600, help="frames timed, after a warm-up of 60")
    parser.add_argument(
        "--no-naming",
        action="store_true",
        help="warn and error thresholds 0: no frame is below warn, so no roads are named (a drive the map agrees with)",
    )
    parser.add_argument(
        "--profile", type=int, default=0, help="also print cProfile's top N functions by own and by total time"
    )
    parser.add_argument(
        "--cold",
        action="store_true",
        help="write 32 MiB between frames, evicting the caches as the node's 33 ms between frames at 30 Hz do",
    )
    args = parser.parse_args()
    os.environ.update(bench_env())  # this process is the node

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix, NavSatStatus

    from mapval_ros.geo import yaw_to_quaternion
    from mapval_ros.memory import NODE_TRIM_THRESHOLD_BYTES, keep_freed_buffers
    from mapval_ros.node.validator import ValidatorNode, _Arrival

    work = Path(tempfile.mkdtemp(prefix="worker_profile_"))
    map_file, _, labels, (frame, half_width) = make_frames(work, 1, None)
    poses = drive_poses(frame, half_width, RATE_HZ, WARM_UP + args.frames)
    keep_freed_buffers(NODE_TRIM_THRESHOLD_BYTES)
    rclpy.init()
    overrides = [
        Parameter("map_file", value=str(map_file)),
        Parameter("tile_radius_m", value=DEFAULT_TILE_RADIUS_M),
        Parameter("coverage_radius_m", value=COVERAGE_RADIUS_M),
    ]
    if args.no_naming:
        overrides += [Parameter(name, value=0.0) for name in THRESHOLDS]
    node = ValidatorNode(parameter_overrides=overrides)
    node._running = False  # this thread is the worker
    node.mailbox.close()
    node._worker.join()
    info = CameraInfo(width=2048, height=1024)
    c = CALIBRATION
    info.k = [c["fx"], 0.0, c["u0"], 0.0, c["fy"], c["v0"], 0.0, 0.0, 1.0]
    image = Image(height=1024, width=2048, encoding="mono8", step=2048)
    image.header.frame_id = "camera"
    image.data = array.array("B", labels[0].tobytes())  # as rclpy gives a received uint8[]
    cpu_ms, profile, named = [], cProfile.Profile(), 0
    evict = np.zeros(32 << 20 if args.cold else 0, np.uint8)  # twice the L3 cache
    gc_ms = {0: 0.0, 1: 0.0, 2: 0.0}
    gc_start = [0.0]

    def on_gc(phase: str, info: dict) -> None:  # the collector's time from the first timed frame on
        if phase == "start":
            gc_start[0] = time.thread_time()
        else:
            gc_ms[info["generation"]] += 1e3 * (time.thread_time() - gc_start[0])

    try:
        for i, pose in enumerate(poses):
            stamp = 1_700_000_000.0 + i / RATE_HZ
            t = Time(sec=int(stamp), nanosec=int(round((stamp - int(stamp)) * 1e9)))
            fix = NavSatFix(latitude=pose.lat, longitude=pose.lon)
            fix.header.stamp = t
            fix.status.status = NavSatStatus.STATUS_FIX
            heading = Imu()
            heading.header.stamp = t
            q = heading.orientation
            q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.yaw)
            info.header.stamp = t
            image.header.stamp = t
            node._on_fix(fix)
            node._on_heading(heading)
            node._on_camera_info(info)
            node.tiles.tile_for(pose.lat, pose.lon, 5.0)  # the tile holder's own thread cuts it: not the worker's
            if args.cold:
                evict += 1
            arrival = _Arrival(image, node.inputs.arrived("segmentation"))
            timed = i >= WARM_UP
            if timed and args.profile:
                profile.enable()
            if i == WARM_UP:
                gc.callbacks.append(on_gc)
            start = time.thread_time()
            node._process(arrival)
            if timed:
                cpu_ms.append(1e3 * (time.thread_time() - start))
                profile.disable()
                named += any(key == "worst_fn_way" for key, _ in node._last_validation.values)
        validated = node.frames_validated
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    cpu = np.array(cpu_ms)
    print(
        json.dumps(
            {
                "frames": len(cpu),
                "validated": validated,
                "frames_with_roads_named": named,
                "worker_cpu_ms_p50": round(float(np.percentile(cpu, 50)), 3),
                "worker_cpu_ms_mean": round(float(cpu.mean()), 3),
                "worker_cpu_ms_p90": round(float(np.percentile(cpu, 90)), 3),
                "worker_cpu_ms_max": round(float(cpu.max()), 3),
                "gc_ms_per_frame_by_generation": {g: round(v / len(cpu), 4) for g, v in gc_ms.items()},
                "load": os.getloadavg(),
            }
        )
    )
    if args.profile:
        stats = pstats.Stats(profile)
        stats.sort_stats("tottime").print_stats(args.profile)
        stats.sort_stats("cumulative").print_stats(args.profile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
