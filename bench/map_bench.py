"""Map layer speed and memory: load time and peak memory per extract, tile time from file and index, index build
rate, and the coverage check a node runs on every frame.

    python bench/map_bench.py [OSM_DIR] [--lanelet2 DIR] [--tiles 50] [--radius 500] [--replicate 8]

Each extract (and each Lanelet2 map in ``--lanelet2``, default ``../shared/data/lanelet2``) is
loaded in a fresh child process, so its peak RSS is its own; a Lanelet2 map's row also gives the
time to import the lanelet2 library, paid once per process and not part of its load time.
``--replicate N`` also builds an index from N×N shifted copies of the largest
extract (a region of N² cities) to time R*Tree tiles on an index far larger than
any test file. Prints one table; figures go to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.map import OsmRoadSource, RoadConfig, open_map, write_index  # noqa: E402
from mapval_ros.map.coverage import COVERAGE_RADIUS_M, no_road_near  # noqa: E402
from mapval_ros.map.lanelet_reader import is_lanelet2_map  # noqa: E402
from mapval_ros.map.osm_reader import ReadCounts  # noqa: E402
from mapval_ros.map.roads import RoadArrays  # noqa: E402
from mapval_ros.map.stats import compute_stats  # noqa: E402


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_one(path: Path, tiles: int, radius: float) -> dict:
    """In a child: load the file, time tiles from it, write the index, time tiles from the index."""
    before = _rss_mb()
    import_s = float("nan")
    if is_lanelet2_map(path):
        start = time.perf_counter()
        import lanelet2.io
        import lanelet2.projection  # noqa: F401

        import_s = time.perf_counter() - start
    start = time.perf_counter()
    source = open_map(path)
    load_s = time.perf_counter() - start
    peak = _rss_mb() - before
    roads = source.roads
    array_mb = (
        sum(
            a.nbytes
            for a in (
                roads.way_id,
                roads.highway,
                roads.width,
                roads.width_source,
                roads.joins,
                roads.offsets,
                roads.lonlat,
            )
        )
        + sum(len(w) for w in roads.area_wkb)
        + sum(len(w) for w in roads.surface_wkb if w is not None)
    ) / 1e6
    centres = _centres(source, tiles)
    file_ms, sizes = _time_tiles(source, centres, radius)
    coverage_us = _time_coverage(source, centres, radius)
    with tempfile.TemporaryDirectory() as tmp:
        index_path = Path(tmp) / "roads.sqlite"
        build_s = write_index(source, index_path)
        with open_map(index_path) as index:
            index_ms, _ = _time_tiles(index, centres, radius)
    return {
        "file": path.name,
        "size_mb": path.stat().st_size / 1e6,
        "ways": source.stats.road_ways or source.stats.road_lanelets,
        "import_s": import_s,
        "pieces": source.stats.road_pieces,
        "load_s": load_s,
        "peak_rss_mb": peak,
        "arrays_mb": array_mb,
        "file_tile_ms": file_ms,
        "index_tile_ms": index_ms,
        "roads_per_tile": float(np.median(sizes)),
        "coverage_us": coverage_us,
        "build_s": build_s,
        "build_ways_per_s": source.stats.road_pieces / build_s,
    }


def _centres(source, n: int) -> list[tuple[float, float]]:
    """Tile centres on road vertices (where a vehicle is), seeded."""
    rng = np.random.default_rng(0)
    lonlat = source.roads.lonlat
    pick = rng.integers(0, len(lonlat), n)
    return [(float(lonlat[i, 1]), float(lonlat[i, 0])) for i in pick]


def _time_coverage(source, centres, radius: float, per_tile: int = 20) -> float:
    """Median thread CPU (µs) of :func:`~mapval_ros.map.coverage.no_road_near` at the node's default radius, at seeded
    points up to 100 m from each tile's centre: the check the node makes on every frame."""
    rng = np.random.default_rng(1)
    times = []
    for lat, lon in centres:
        tile = source.tile(lat, lon, radius)
        cx, cy = tile.center_xy
        for dx, dy in rng.uniform(-100.0, 100.0, (per_tile, 2)):
            plat, plon = (float(v) for v in tile.frame.to_geodetic(cx + dx, cy + dy))
            start = time.thread_time()
            no_road_near(tile, plat, plon, COVERAGE_RADIUS_M)
            times.append((time.thread_time() - start) * 1e6)
    return float(np.median(times))


def _time_tiles(source, centres, radius: float) -> tuple[list[float], list[int]]:
    source.tile(*centres[0], radius)  # warm-up
    times, sizes = [], []
    for lat, lon in centres:
        start = time.perf_counter()
        tile = source.tile(lat, lon, radius)
        times.append((time.perf_counter() - start) * 1000.0)
        sizes.append(len(tile))
    return [float(np.median(times)), float(np.percentile(times, 95))], sizes


def replicated(path: Path, n: int, tiles: int, radius: float) -> dict:
    """An index of n×n copies of one extract, shifted by the extract's size: tiles from a region-sized index."""
    base = open_map(path)
    r = base.roads
    min_lon, min_lat, max_lon, max_lat = base.bbox
    step = np.array([max_lon - min_lon, max_lat - min_lat]) * 1.05
    shifts = [np.array([i, j]) * step for i in range(n) for j in range(n)]
    lengths = r.lengths
    roads = RoadArrays(
        classes=r.classes,
        way_id=np.concatenate([r.way_id + k * 10**10 for k in range(len(shifts))]),
        highway=np.tile(r.highway, len(shifts)),
        width=np.tile(r.width, len(shifts)),
        width_source=np.tile(r.width_source, len(shifts)),
        joins=np.tile(r.joins, len(shifts)),
        offsets=np.concatenate([[0], np.cumsum(np.tile(lengths, len(shifts)))]),
        lonlat=np.concatenate([r.lonlat + s for s in shifts]),
        area_id=np.zeros(0, dtype=np.int64),
        area_highway=np.zeros(0, dtype=np.int16),
        area_wkb=np.zeros(0, dtype=object),
        surface_wkb=np.empty(len(shifts) * len(r), dtype=object),
        name=np.tile(r.name, len(shifts)),
        area_name=np.zeros(0, dtype=object),
    )
    counts = ReadCounts(road_ways=len(roads), ways_per_class=Counter())
    source = OsmRoadSource(path, RoadConfig.default(), roads, compute_stats(roads, counts, str(path), "osm"))
    centres = _centres(source, tiles)
    with tempfile.TemporaryDirectory() as tmp:
        index_path = Path(tmp) / "region.sqlite"
        build_s = write_index(source, index_path)
        size_mb = index_path.stat().st_size / 1e6
        with open_map(index_path) as index:
            index_ms, sizes = _time_tiles(index, centres, radius)
    file_ms, _ = _time_tiles(source, centres, radius)
    return {
        "file": f"{path.name} x{n * n}",
        "size_mb": size_mb,
        "ways": len(roads),
        "pieces": len(roads),
        "import_s": float("nan"),
        "load_s": float("nan"),
        "peak_rss_mb": float("nan"),
        "arrays_mb": roads.lonlat.nbytes / 1e6,
        "file_tile_ms": file_ms,
        "index_tile_ms": index_ms,
        "roads_per_tile": float(np.median(sizes)),
        "build_s": build_s,
        "build_ways_per_s": len(roads) / build_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("osm_dir", type=Path, nargs="?", default=ROOT.parent / "shared" / "data" / "osm")
    parser.add_argument(
        "--lanelet2",
        type=Path,
        default=ROOT.parent / "shared" / "data" / "lanelet2",
        help="a folder of Lanelet2 maps (*.osm) to measure too",
    )
    parser.add_argument("--tiles", type=int, default=50, help="tile queries per extract")
    parser.add_argument("--radius", type=float, default=500.0, help="tile radius, metres")
    parser.add_argument("--replicate", type=int, default=8, help="N for the N×N region index (0: skip)")
    parser.add_argument("--one", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure_one(args.one, args.tiles, args.radius)))
        return
    rows = []
    files = sorted(p for p in args.osm_dir.iterdir() if p.name.endswith((".osm", ".pbf", ".osm.gz", ".osm.bz2")))
    hd_maps = sorted(args.lanelet2.glob("*.osm")) if args.lanelet2.is_dir() else []
    for path in files + hd_maps:
        out = subprocess.run(
            [sys.executable, __file__, "--one", str(path), "--tiles", str(args.tiles), "--radius", str(args.radius)],
            capture_output=True,
            text=True,
            check=True,
        )
        rows.append(json.loads(out.stdout))
    if args.replicate > 0 and files:
        largest = max(files, key=lambda p: p.stat().st_size if p.suffix == ".pbf" else 0)
        rows.append(replicated(largest, args.replicate, args.tiles, args.radius))
    print(
        f"tile radius {args.radius:.0f} m, {args.tiles} tiles per map centred on road vertices; times median / p95; "
        "Lanelet2 maps: ways = road lanelets"
    )
    head = (
        f"{'map':<44} {'MB':>6} {'ways':>7} {'load s':>7} {'peak MB':>8} {'arrays MB':>9} "
        f"{'file tile ms':>13} {'index tile ms':>14} {'roads/tile':>10} {'index ways/s':>12} {'coverage µs':>11}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['file']:<44} {r['size_mb']:>6.2f} {r['ways']:>7} {r['load_s']:>7.3f} {r['peak_rss_mb']:>8.1f} "
            f"{r['arrays_mb']:>9.2f} {r['file_tile_ms'][0]:>6.1f}/{r['file_tile_ms'][1]:<6.1f} "
            f"{r['index_tile_ms'][0]:>7.1f}/{r['index_tile_ms'][1]:<6.1f} {r['roads_per_tile']:>10.0f} "
            f"{r['build_ways_per_s']:>12.0f} {r.get('coverage_us', math.nan):>11.0f}"
        )
    for r in rows:
        if not math.isnan(r["import_s"]):
            print(f"{r['file']}: importing the lanelet2 library took {r['import_s']:.3f} s before the load")


if __name__ == "__main__":
    main()
