"""Grid search (the paper's) against dense search: time per frame and pose error, same frames, same radius.

    python bench/localize_bench.py [--map OSM ...] [--frames 45] [--radius 15] [--gps-noise 3]
                                   [--heading-noise 2] [--lateral-jitter 0] [--heading-jitter 0]
                                   [--size 1024x512] [--seed 1]

Frames: ground-truth labels ray-cast by the ``mapval synth`` renderer over each map
(default: three real extracts from ``../shared/data/osm``, else the generated town)
at poses drawn as ``mapval synth`` draws them: on the right lane a quarter of the
width from the centre line, heading exactly along the road. Real vehicles are
not there exactly; ``--lateral-jitter M`` and ``--heading-jitter DEG`` move each
true pose by a uniform lateral offset of ±M and a Gaussian heading deviation
(σ DEG) before rendering. The GPS fix of each frame is its true pose plus seeded
Gaussian noise (σ ``--gps-noise`` m east and north, ``--heading-noise`` degrees).
Each frame is corrected by both methods; the errors are measured against the
true pose along and across the true heading. The process is pinned to one CPU and
OpenCV to one thread; besides wall time the thread CPU time is printed, since on
a shared machine the wall time measures the neighbours too (load average printed).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.geo import GeoPose  # noqa: E402
from mapval_ros.localize import DenseSearch, grid_search  # noqa: E402
from mapval_ros.localize.search import along_across  # noqa: E402
from mapval_ros.map import open_map  # noqa: E402
from mapval_ros.synth.generate import sample_poses  # noqa: E402
from mapval_ros.synth.options import parse_size  # noqa: E402
from mapval_ros.synth.raycast import render  # noqa: E402
from mapval_ros.synth.town import write_town  # noqa: E402
from mapval_ros.synth.world import GroundRaster, Pose2D, place_parked_cars  # noqa: E402
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel  # noqa: E402
from mapval_ros.validation.validator import FrameValidator  # noqa: E402

OSM = ROOT.parent / "shared" / "data" / "osm"
DEFAULT_MAPS = ("darmstadt-komponistenviertel.osm.pbf", "darmstadt-bismarckstr.osm.pbf", "berlin-miraustr.osm.pbf")


def scenes(source, count: int, camera: CameraModel, rng: np.random.Generator, lateral_m: float, heading_deg: float):
    """(labels, true pose) of ``count`` frames on the map of ``source``."""
    min_lon, min_lat, max_lon, max_lat = source.bbox
    tile = source.tile(0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon), 800.0)
    out = []
    for pose, _width in sample_poses(tile, count, rng):
        side = rng.uniform(-lateral_m, lateral_m) if lateral_m else 0.0
        turn = math.radians(rng.normal(0.0, heading_deg)) if heading_deg else 0.0
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        pose = Pose2D(pose.x - s * side, pose.y + c * side, pose.yaw + turn)
        raster = GroundRaster(tile, pose.x, pose.y)
        labels = render(camera, raster, place_parked_cars(tile, pose, rng), pose, rng).labels
        lat, lon = tile.frame.to_geodetic(pose.x, pose.y)
        out.append((labels, GeoPose(float(lat), float(lon), pose.yaw)))
    return out


def noisy(true: GeoPose, frame, rng: np.random.Generator, sigma_m: float, sigma_deg: float) -> GeoPose:
    """The GPS fix: the true pose plus Gaussian noise, through the tile's local frame."""
    east, north = rng.normal(0.0, sigma_m, 2)
    x, y = frame.to_local(true.lat, true.lon)
    lat, lon = frame.to_geodetic(float(x) + east, float(y) + north)
    return GeoPose(float(lat), float(lon), true.yaw + math.radians(rng.normal(0.0, sigma_deg)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, action="append", default=None)
    parser.add_argument("--frames", type=int, default=40, help="frames in all (split over the maps)")
    parser.add_argument("--radius", type=float, default=15.0)
    parser.add_argument("--gps-noise", type=float, default=3.0)
    parser.add_argument("--heading-noise", type=float, default=2.0)
    parser.add_argument("--lateral-jitter", type=float, default=0.0, metavar="M")
    parser.add_argument("--heading-jitter", type=float, default=0.0, metavar="DEG")
    parser.add_argument("--size", default="1024x512")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)
    maps = args.map or [OSM / m for m in DEFAULT_MAPS if (OSM / m).is_file()]
    if not maps:
        maps = [write_town(Path(os.environ.get("TMPDIR", "/tmp")) / "localize_bench_town.osm")]
    size = parse_size(args.size)
    camera = CameraModel.from_json(EXAMPLE_CALIBRATION).scaled(*size)
    validator = FrameValidator(camera, size)
    dense = DenseSearch(validator, args.radius)
    per_map = max(1, math.ceil(args.frames / len(maps)))
    rng = np.random.default_rng(args.seed)
    rows = {"grid": [], "dense": []}
    uncorrected = {"grid": 0, "dense": 0}
    for map_path in maps:
        source = open_map(map_path)
        for labels, true in scenes(source, per_map, camera, rng, args.lateral_jitter, args.heading_jitter):
            tile = source.tile(true.lat, true.lon, 2 * args.radius + validator.grid.reach_m + 10)
            gps = noisy(true, tile.frame, rng, args.gps_noise, args.heading_noise)
            frame = validator.bev_frame(labels)
            tx, ty = tile.to_local(true.lat, true.lon)
            for method in ("grid", "dense"):
                wall, cpu = time.perf_counter(), time.thread_time()
                result = (
                    grid_search(validator, frame, tile, gps, args.radius)
                    if method == "grid"
                    else dense(frame, tile, gps)
                )
                wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
                uncorrected[method] += not result.corrected
                x, y = tile.to_local(result.pose.lat, result.pose.lon)
                along, across = along_across(float(x - tx), float(y - ty), true.yaw)
                rows[method].append(
                    (
                        abs(float(along)),
                        abs(float(across)),
                        abs(math.degrees(math.remainder(result.pose.yaw - true.yaw, 2 * math.pi))),
                        result.dice_before,
                        result.dice_after,
                        wall,
                        cpu,
                        result.candidates,
                        result.confidence_along,
                    )
                )
    print(
        f"{len(rows['grid'])} frames on {', '.join(p.name for p in maps)}; radius {args.radius:g} m; GPS noise "
        f"σ {args.gps_noise:g} m, heading σ {args.heading_noise:g}°; true poses jittered ±{args.lateral_jitter:g} m, "
        f"σ {args.heading_jitter:g}°; {size[0]}x{size[1]} labels; load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'method':7} {'position p50 m':>14} {'across p50/p90 m':>17} {'along p50/p90 m':>16} {'heading p50 °':>13} "
        f"{'dice before':>12} {'dice after':>12} {'after>=before':>13} {'wall p50/p90 ms':>16} {'cpu p50 ms':>10} "
        f"{'candidates':>10} {'uncorrected':>11}"
    )
    medians = {}
    for method, data in rows.items():
        a = np.array(data, dtype=float)
        position = np.median(np.hypot(a[:, 0], a[:, 1]))
        medians[method] = (np.median(a[:, 1]), np.median(a[:, 6]), position)
        print(
            f"{method:7} {position:14.3f} {np.median(a[:, 1]):8.3f}/{np.percentile(a[:, 1], 90):<8.3f} "
            f"{np.median(a[:, 0]):7.2f}/{np.percentile(a[:, 0], 90):<8.2f} {np.median(a[:, 2]):13.2f} "
            f"{np.nanmean(a[:, 3]):6.2f}±{np.nanstd(a[:, 3]):<5.2f} "
            f"{np.nanmean(a[:, 4]):6.3f}±{np.nanstd(a[:, 4]):<5.3f} "
            f"{np.mean(a[:, 4] >= a[:, 3] - 1e-12):13.2f} "
            f"{1e3 * np.median(a[:, 5]):7.1f}/{1e3 * np.percentile(a[:, 5], 90):<8.1f} "
            f"{1e3 * np.median(a[:, 6]):10.1f} {np.mean(a[:, 7]):10.0f} {uncorrected[method]:11d}"
        )
    for method, data in rows.items():
        a = np.array(data, dtype=float)
        sure = a[:, 8] >= 0.01
        print(
            f"{method}: confidence along ≥ 0.01 in {sure.sum()} frames, along error p50/p90 "
            f"{np.median(a[sure, 0]) if sure.any() else math.nan:.2f}/"
            f"{np.percentile(a[sure, 0], 90) if sure.any() else math.nan:.2f} m; in the other {(~sure).sum()} "
            f"{np.median(a[~sure, 0]) if (~sure).any() else math.nan:.2f}/"
            f"{np.percentile(a[~sure, 0], 90) if (~sure).any() else math.nan:.2f} m"
        )
    print(
        f"dense vs grid: {medians['grid'][1] / medians['dense'][1]:.1f}x less CPU per frame (median); "
        f"median position error {medians['dense'][2]:.3f} m vs {medians['grid'][2]:.3f} m, "
        f"across the road {medians['dense'][0]:.3f} m vs {medians['grid'][0]:.3f} m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
