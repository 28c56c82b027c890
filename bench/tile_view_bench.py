"""The attribution's view on a fresh tile raster (as a study frame in a grid cell of its own gets it): thread CPU a
view, block fills a view and their cost, at 400 poses on the roads of a real map's tile, headings at random.

    python bench/tile_view_bench.py      # pinned to one CPU by the caller: taskset -c 0 python bench/...

Run it from two checkouts alternating to compare them (the figures are this checkout's code).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mapval_ros.map import open_map  # noqa: E402
from mapval_ros.validation import tile_raster  # noqa: E402
from mapval_ros.validation.attribution import RoadAttributor  # noqa: E402
from mapval_ros.validation.bev import BevGrid  # noqa: E402

MAP = ROOT.parent / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
POSES = 400


def main() -> int:
    source = open_map(MAP)
    west, south, east, north = source.bbox
    tile = source.tile(0.5 * (south + north), 0.5 * (west + east), 300.0)
    seg = tile.segments
    rng = np.random.default_rng(5)
    fill = tile_raster.TileRaster._fill
    fills = [0.0, 0]

    def timed_fill(raster: tile_raster.TileRaster, r: int, c: int) -> None:
        start = time.thread_time()
        fill(raster, r, c)
        fills[0] += time.thread_time() - start
        fills[1] += 1

    tile_raster.TileRaster._fill = timed_fill  # type: ignore[method-assign,assignment]
    cpu, blocks = [], []
    for i in rng.choice(len(seg), POSES):
        x, y = (float(v) for v in 0.5 * (seg.start[i] + seg.end[i]))
        attributor = RoadAttributor(BevGrid())  # a fresh raster a view
        start = time.thread_time()
        view = attributor.view(tile, x, y, float(rng.uniform(-math.pi, math.pi)))
        cpu.append(time.thread_time() - start)
        blocks.append(int(view.raster.filled.sum()))
    print(
        f"{ROOT.name}: view CPU p50 {1e3 * np.median(cpu):.3f} ms, mean {1e3 * np.mean(cpu):.3f} ms; "
        f"{np.mean(blocks):.3f} blocks filled a view, {1e3 * fills[0] / fills[1]:.3f} ms a fill"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
