"""Per-frame ``FrameValidator.validate`` speed and memory on one core.

    python bench/validate_bench.py [--frames 400] [--map OSM] [--labels PNG] [--bev XMIN,XMAX,HALFWIDTH,CELL]
    python bench/validate_bench.py --profile plain|attribution|bev   # cProfile of that call only, top 20
    python bench/validate_bench.py --profile steps   # thread CPU p50 of each step, called one by one

Labels: a real 2048×1024 PIDNet prediction (colour, decoded once to labelIds) from
``../shared/data`` when present, else a ray-cast road scene. Map: a real OSM extract
(default ``../shared/data/osm/darmstadt-luisenplatz.osm.pbf``), one 300 m tile; the
poses walk along its road segments, so each frame rasterises a different piece of
map. Prints p50/p99 per step (warp, raster, metrics, overlay; wall clock), the
whole call's wall time and its thread CPU time (what the call costs when other
processes share the core), without overlays, with the road attribution (errors
named by their road; run alternately with the plain call on each pose, so the two
see the same load), with the BEV overlay, and with both overlays, and the peak
memory. The process is pinned to one CPU and OpenCV to one
thread; the load average is printed because p99 wall time on a shared machine
measures the neighbours as much as this code.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pstats
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.geo import GeoPose  # noqa: E402
from mapval_ros.map import open_map  # noqa: E402
from mapval_ros.validation.bev import BevGrid  # noqa: E402
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel  # noqa: E402
from mapval_ros.validation.fov import scanline_crossings  # noqa: E402
from mapval_ros.validation.labels import NAME_TO_ID, decode_labels  # noqa: E402
from mapval_ros.validation.metrics import EdgeTolerance  # noqa: E402
from mapval_ros.validation.validator import FrameValidator  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"


def synthetic_labels(cam: CameraModel) -> np.ndarray:
    """A 7 m road straight ahead, sidewalk beside it, sky above the horizon."""
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    x, y, down = cam.ground_points(u, v)
    labels = np.full(u.shape, NAME_TO_ID["sky"], dtype=np.uint8)
    labels[down] = np.where(np.abs(y[down]) < 3.5, NAME_TO_ID["road"], NAME_TO_ID["sidewalk"])
    return labels


def poses_along(tile, count: int) -> list[GeoPose]:
    """Poses on segment midpoints, heading along the segment, cycling through the tile."""
    seg = tile.segments
    if len(seg) == 0:
        raise SystemExit("map tile has no road segments")
    order = np.argsort(-seg.length)[: max(1, min(len(seg), 200))]
    poses = []
    for k in range(count):
        i = order[k % len(order)]
        mid = 0.5 * (seg.start[i] + seg.end[i])
        lat, lon = tile.frame.to_geodetic(mid[0], mid[1])
        poses.append(GeoPose(float(lat), float(lon), float(seg.yaw[i])))
    return poses


def run(validator: FrameValidator, labels: np.ndarray, tile, poses, **kwargs) -> dict[str, np.ndarray]:
    """Per-step times (ms) of ``validate`` with ``kwargs`` over the poses."""
    return run_alternating([validator], labels, tile, poses, [kwargs])[0]


def run_alternating(
    validators: list[FrameValidator], labels: np.ndarray, tile, poses, configs: list[dict]
) -> list[dict[str, np.ndarray]]:
    """Each pose validated once per configuration (keyword sets) in turn, each by its own validator: one table per
    configuration, measured under the same load (a validator keeps its last map raster, so the second call at a
    pose would not fill the map)."""
    steps = [
        {"warp": [], "raster": [], "metrics": [], "attribution": [], "overlay": [], "wall": [], "cpu": []}
        for _ in configs
    ]
    for pose in poses:
        for validator, config, table in zip(validators, configs, steps, strict=True):
            cpu = time.thread_time()
            start = time.perf_counter()
            result = validator.validate(labels, tile, pose, **config)
            wall = 1e3 * (time.perf_counter() - start)
            cpu = 1e3 * (time.thread_time() - cpu)
            t = result.timing
            for name, value in (
                ("warp", t.warp_ms),
                ("raster", t.raster_ms),
                ("metrics", t.metrics_ms),
                ("attribution", t.attribution_ms),
                ("overlay", t.overlay_ms),
                ("wall", wall),
                ("cpu", cpu),
            ):
                table[name].append(value)
    return [{name: np.array(values) for name, values in table.items()} for table in steps]


def report(title: str, steps: dict[str, np.ndarray]) -> None:
    cells = "  ".join(f"{name} {np.percentile(v, 50):6.3f}/{np.percentile(v, 99):6.3f}" for name, v in steps.items())
    print(f"{title:<28} p50/p99 ms  {cells}")


PROFILED = {"plain": {}, "attribution": {"attribution": True}, "bev": {"overlay": True}}


def profile(validator: FrameValidator, labels: np.ndarray, tile, poses, name: str) -> None:
    """The top of a cProfile of ``validate`` in one configuration, by own time (where the time goes)."""
    profiler = cProfile.Profile()
    profiler.enable()
    run(validator, labels, tile, poses, **PROFILED[name])
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).strip_dirs().sort_stats("tottime").print_stats(20)
    print(f"cProfile of validate ({name}), {len(poses)} calls:")
    print("\n".join(line for line in out.getvalue().splitlines() if line.strip())[:6000])


def steps(validator: FrameValidator, labels: np.ndarray, tile, poses) -> None:
    """Thread CPU time (p50 over the poses) of each step of ``validate``, each called alone on every pose in turn."""
    frame = validator.bev_frame(labels)
    raster, attributor = validator.raster, validator.attributor
    local = []
    for pose in poses:
        x, y = tile.to_local(pose.lat, pose.lon)
        local.append((float(x), float(y), pose.yaw))
    rings = [raster.rings_near(tile, *xyz) for xyz in local]
    crossings = [scanline_crossings(validator.grid, r, *xyz) for r, xyz in zip(rings, local, strict=True)]
    maps = [raster.rasterize_crossings(c) for c in crossings]
    errors = [frame.errors(m) for m in maps]
    edge = EdgeTolerance(1.0, validator.grid.cell)

    def tolerant(map_road: np.ndarray) -> tuple:
        bands = edge.bands(map_road)
        return frame.score(map_road, bands), frame.errors(map_road, bands)

    start = time.thread_time()
    views = [attributor.view(tile, *xyz) for xyz in local]  # the first views fill the tile raster's blocks
    filled = int(attributor.rasters.raster(tile).filled.sum())
    print(
        f"tile raster for the attribution: the {len(poses)} poses' first views fill {filled} blocks, "
        f"{1e3 * (time.thread_time() - start) / max(filled, 1):.2f} ms CPU a block"
    )
    table = {
        "warp and classes (bev_frame)": lambda k: validator.bev_frame(labels),
        "pose to the tile's metres": lambda k: tile.to_local(poses[k].lat, poses[k].lon),
        "roads near and their edges": lambda k: raster.rings_near(tile, *local[k]),
        "scanline crossings": lambda k: scanline_crossings(validator.grid, rings[k], *local[k]),
        "fill": lambda k: raster.rasterize_crossings(crossings[k]),
        "score and error masks": lambda k: (frame.score(maps[k]), frame.errors(maps[k])),
        "the same with a 1 m map-edge tolerance": lambda k: tolerant(maps[k]),
        "attribution: view on the tile raster": lambda k: attributor.view(tile, *local[k]),
        "attribution: roads of the errors": lambda k: attributor.attribute_view(views[k], errors[k].fp, errors[k].fn),
    }
    print(f"thread CPU p50 per step over {len(poses)} poses (ms):")
    for name, call in table.items():
        times = []
        for k in range(len(poses)):
            start = time.thread_time()
            call(k)
            times.append(1e3 * (time.thread_time() - start))
        print(f"  {name:<40} {np.percentile(times, 50):.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--map", type=Path, default=SHARED / "osm" / "darmstadt-luisenplatz.osm.pbf")
    parser.add_argument(
        "--labels",
        type=Path,
        default=SHARED / "cityscapes" / "pidnet_predictions" / "frankfurt_000000_002196_leftImg8bit.png",
    )
    parser.add_argument("--bev", type=BevGrid.parse, default=BevGrid())
    parser.add_argument(
        "--profile", choices=[*sorted(PROFILED), "steps"], help="profile this call (or its steps) instead of timing"
    )
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)

    cam = CameraModel.from_json(EXAMPLE_CALIBRATION)
    if args.labels.is_file():
        rgb = cv2.cvtColor(cv2.imread(str(args.labels)), cv2.COLOR_BGR2RGB)
        decode_labels(rgb[:1, :1], "color")  # builds the packed-RGB table once
        decode_ms = []
        for _ in range(50):
            start = time.perf_counter()
            labels = decode_labels(rgb, "color")
            decode_ms.append(1e3 * (time.perf_counter() - start))
        print(
            f"colour decode 2048×1024: p50 {np.percentile(decode_ms, 50):.2f} ms, "
            f"p99 {np.percentile(decode_ms, 99):.2f} ms"
        )
        source = f"PIDNet prediction {args.labels.name}"
    else:
        labels = synthetic_labels(cam)
        source = "ray-cast straight road"
    if not args.map.is_file():
        raise SystemExit(f"no map at {args.map}: pass --map OSM")
    roads = open_map(args.map)
    lon0, lat0, lon1, lat1 = roads.bbox
    tile = roads.tile(0.5 * (lat0 + lat1), 0.5 * (lon0 + lon1), 300.0)
    poses = poses_along(tile, args.frames)
    print(
        f"labels: {source}, {labels.shape[1]}×{labels.shape[0]} labelIds; map: {args.map.name}, "
        f"{len(tile)} roads in a 300 m tile; {args.frames} frames; grid {args.bev} = "
        f"{args.bev.rows}×{args.bev.cols} cells; one core, cv2 threads {cv2.getNumThreads()}"
    )

    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start = time.perf_counter()
    validator = FrameValidator(cam, (labels.shape[1], labels.shape[0]), args.bev)
    print(f"set-up (warp tables): {1e3 * (time.perf_counter() - start):.1f} ms")
    run(validator, labels, tile, poses[:20], overlay=True, camera_overlay=True)  # warm-up, lazy tables
    if args.profile == "steps":
        steps(validator, labels, tile, poses)
        return 0
    if args.profile:
        profile(validator, labels, tile, poses, args.profile)
        return 0
    naming = FrameValidator(cam, (labels.shape[1], labels.shape[0]), args.bev)
    run(naming, labels, tile, poses[:20], attribution=True)  # warm-up
    plain, attributed = run_alternating([validator, naming], labels, tile, poses, [{}, {"attribution": True}])
    bev = run(validator, labels, tile, poses, overlay=True)
    # Memory in separate passes: tracemalloc slows every allocation and would distort the times.
    tracemalloc.start()
    run(validator, labels, tile, poses[:50])
    _, peak_plain = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    run(validator, labels, tile, poses[:50], overlay=True)
    _, peak_bev = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    both = run(validator, labels, tile, poses[: max(20, args.frames // 4)], overlay=True, camera_overlay=True)
    report("no overlay", plain)
    report("no overlay, attribution", attributed)
    report("BEV overlay", bev)
    report("BEV + camera overlay", both)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"peak Python allocations per validate call: {peak_plain / 1e6:.2f} MB (no overlay), "
        f"{peak_bev / 1e6:.2f} MB (BEV overlay); process peak RSS {rss:.0f} MB "
        f"({rss - rss_before:+.0f} MB from set-up and the run)"
    )
    dice = [validator.validate(labels, tile, p).metrics.dice for p in poses[:50]]
    print(
        f"sanity: dice over the first 50 poses (prediction and map do not belong together): "
        f"median {np.nanmedian(dice):.3f}, NaN {int(np.sum(np.isnan(dice)))}"
    )
    added = {clock: np.percentile(attributed[clock], 50) - np.percentile(plain[clock], 50) for clock in ("wall", "cpu")}
    print(
        f"attribution adds p50 {added['wall']:+.3f} ms wall, {added['cpu']:+.3f} ms CPU "
        f"(x{np.percentile(attributed['cpu'], 50) / np.percentile(plain['cpu'], 50):.2f} of the plain call's CPU)"
    )
    # Issue 23's targets: CPU p50 ≤ 0.5 ms without overlay, ≤ 1.0 ms with the roads named; BEV overlay p99 ≤ 10 ms.
    for name, values, percentile, limit in (
        ("no overlay, CPU p50", plain["cpu"], 50, 0.5),
        ("roads named, CPU p50", attributed["cpu"], 50, 1.0),
        ("BEV overlay, CPU p99", bev["cpu"], 99, 10.0),
        ("BEV overlay, wall p99", bev["wall"], 99, 10.0),
    ):
        value = np.percentile(values, percentile)
        print(f"target {name} ≤ {limit:g} ms: {value:.3f} ms,", "met" if value <= limit else "NOT met")
    print(f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    return 0 if math.isfinite(np.percentile(plain["wall"], 50)) else 1


if __name__ == "__main__":
    sys.exit(main())
