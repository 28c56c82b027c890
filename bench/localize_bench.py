"""Grid search (the paper's) against dense search: time per frame and pose error, same frames, same radius.

    python bench/localize_bench.py [--map OSM ...] [--frames 40] [--radius 15] [--gps-noise 3]
                                   [--heading-noise 2] [--size 1024x512] [--seed 1] [--work DIR]

Frames: ``mapval synth`` scenes (ground-truth labels ray-cast over the map) on each
map (default: three real extracts from ``../shared/data/osm``, else the generated
town), generated once into ``--work`` (default a temporary folder) and reused when
present. The GPS fix of each frame is its true pose plus seeded Gaussian noise
(σ ``--gps-noise`` m east and north, ``--heading-noise`` degrees). Each frame is
corrected by both methods; the errors are measured against the true pose along
and across the true road direction. The process is pinned to one CPU and OpenCV
to one thread; besides wall time the thread CPU time is printed, since on a
shared machine the wall time measures the neighbours too (load average printed).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.camera import CameraModel  # noqa: E402
from mapval_ros.dataset import CityscapesDataset, read_label_png  # noqa: E402
from mapval_ros.geo import GeoPose  # noqa: E402
from mapval_ros.localize import DenseSearch, grid_search  # noqa: E402
from mapval_ros.localize.search import along_across, grid_reach  # noqa: E402
from mapval_ros.map import open_map  # noqa: E402
from mapval_ros.synth.generate import parse_size, read_truth, synthesize  # noqa: E402
from mapval_ros.validator import FrameValidator  # noqa: E402

OSM = ROOT.parent / "shared" / "data" / "osm"
DEFAULT_MAPS = ("darmstadt-komponistenviertel.osm.pbf", "darmstadt-bismarckstr.osm.pbf", "berlin-miraustr.osm.pbf")


def noisy(truth: dict, frame, rng: np.random.Generator, sigma_m: float, sigma_deg: float) -> tuple[GeoPose, GeoPose]:
    """(true pose, GPS pose = true + noise) of a synth truth record, through the tile's local frame."""
    true = GeoPose.from_compass(truth["true_lat"], truth["true_lon"], truth["true_heading_deg"])
    east, north = rng.normal(0.0, sigma_m, 2)
    x, y = frame.to_local(true.lat, true.lon)
    lat, lon = frame.to_geodetic(float(x) + east, float(y) + north)
    return true, GeoPose(float(lat), float(lon), true.yaw + math.radians(rng.normal(0.0, sigma_deg)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, action="append", default=None)
    parser.add_argument("--frames", type=int, default=40, help="frames in all (split over the maps)")
    parser.add_argument("--radius", type=float, default=15.0)
    parser.add_argument("--gps-noise", type=float, default=3.0)
    parser.add_argument("--heading-noise", type=float, default=2.0)
    parser.add_argument("--size", default="1024x512")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--work", type=Path, default=None, help="folder for the generated scenes (kept, reused)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)
    maps = args.map or [OSM / m for m in DEFAULT_MAPS if (OSM / m).is_file()] or [None]
    work = args.work or Path(tempfile.mkdtemp(prefix="localize_bench_"))
    size = parse_size(args.size)
    per_map = max(1, math.ceil(args.frames / len(maps)))
    rng = np.random.default_rng(args.seed)
    rows = {"grid": [], "dense": []}
    for k, map_path in enumerate(maps):
        root = work / f"map{k}"
        if not (root / "synth_truth.json").is_file():
            synthesize(root, map_path, frames=per_map, seed=args.seed + k, size=size)
        truths = read_truth(root)
        source = open_map(map_path if map_path is not None else root / "town.osm")
        validator = dense = None
        for ref in CityscapesDataset(root).frames("val"):
            labels = read_label_png(ref.label_ids)
            if validator is None:
                validator = FrameValidator(CameraModel.from_json(ref.camera), (labels.shape[1], labels.shape[0]))
                dense = DenseSearch(validator, args.radius)
            truth = truths[ref.name]
            tile = source.tile(truth["true_lat"], truth["true_lon"], 2 * args.radius + grid_reach(validator.grid) + 10)
            true, gps = noisy(truth, tile.frame, rng, args.gps_noise, args.heading_noise)
            frame = validator.bev_frame(labels)
            tx, ty = tile.to_local(true.lat, true.lon)
            for method in ("grid", "dense"):
                wall, cpu = time.perf_counter(), time.thread_time()
                result = grid_search(validator, frame, tile, gps, args.radius) if method == "grid" \
                    else dense(frame, tile, gps)
                wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
                x, y = tile.to_local(result.pose.lat, result.pose.lon)
                along, across = along_across(float(x - tx), float(y - ty), true.yaw)
                rows[method].append((abs(float(along)), abs(float(across)),
                                     abs(math.degrees(math.remainder(result.pose.yaw - true.yaw, 2 * math.pi))),
                                     result.dice_before, result.dice_after, wall, cpu, result.candidates,
                                     result.confidence_along))
    print(f"{len(rows['grid'])} frames on {', '.join(p.name if p else 'the town' for p in maps)}; radius "
          f"{args.radius:g} m; GPS noise σ {args.gps_noise:g} m, heading σ {args.heading_noise:g}°; {size[0]}x{size[1]} "
          f"labels; scenes in {work}; load average {os.getloadavg()[0]:.1f}")
    print(f"{'method':7} {'position p50 m':>14} {'across p50/p90 m':>17} {'along p50/p90 m':>16} {'heading p50 °':>13} "
          f"{'dice before':>12} {'dice after':>12} {'after>=before':>13} {'wall p50/p90 ms':>16} {'cpu p50 ms':>10} "
          f"{'candidates':>10}")
    medians = {}
    for method, data in rows.items():
        a = np.array(data, dtype=float)
        position = np.median(np.hypot(a[:, 0], a[:, 1]))
        medians[method] = (np.median(a[:, 1]), np.median(a[:, 6]), position)
        print(f"{method:7} {position:14.3f} {np.median(a[:, 1]):8.3f}/{np.percentile(a[:, 1], 90):<8.3f} "
              f"{np.median(a[:, 0]):7.2f}/{np.percentile(a[:, 0], 90):<8.2f} {np.median(a[:, 2]):13.2f} "
              f"{np.mean(a[:, 3]):6.2f}±{np.std(a[:, 3]):<5.2f} {np.mean(a[:, 4]):6.3f}±{np.std(a[:, 4]):<5.3f} "
              f"{np.mean(a[:, 4] >= a[:, 3]):13.2f} {1e3 * np.median(a[:, 5]):7.1f}/{1e3 * np.percentile(a[:, 5], 90):<8.1f} "
              f"{1e3 * np.median(a[:, 6]):10.1f} {np.mean(a[:, 7]):10.0f}")
    print(f"dense vs grid: {medians['grid'][1] / medians['dense'][1]:.1f}x less CPU per frame (median); "
          f"median position error {medians['dense'][2]:.3f} m vs {medians['grid'][2]:.3f} m, "
          f"across the road {medians['dense'][0]:.3f} m vs {medians['grid'][0]:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
