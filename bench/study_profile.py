"""Where one study frame's CPU goes: cProfile (CPU clock) of the task the study's workers run, both passes.

    python bench/study_profile.py [--data /tmp/mapval_study_bench] [--frames 36] [--top 12] [--edge-tolerance 1]
                                  [--plain]

On the full-size frames ``bench/study_bench.py`` generated and replicated (run it
first; ``--data`` is its work folder). The first pass reads, decodes, corrects and
validates each frame on the given map, as the study's first pass does; the second
works from the first pass's views of each frame in a fresh context, as the pass on
the repaired map does (here on the same map, so the correction is searched again
and the figures are those of a second pass with nothing cached). Per pass: the CPU
a frame and the functions that take most of it (own time, ms a frame), then the
main parts (cumulative, ms a frame). cProfile adds its own cost to every call, most to small Python
functions: ``--plain`` times the parts alone instead (thread CPU of each call, no profiler), three
times a pass.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.cli.study_cmd import select_frames  # noqa: E402
from mapval_ros.dataset import find_predictions  # noqa: E402
from mapval_ros.localize.dense import DenseSearch  # noqa: E402
from mapval_ros.map.tile_cache import TileCache  # noqa: E402
from mapval_ros.study import frame as study_frame  # noqa: E402
from mapval_ros.study.config import StudyConfig  # noqa: E402
from mapval_ros.validation.tile_raster import TileRasters  # noqa: E402
from mapval_ros.validation.validator import FrameValidator  # noqa: E402

#: (label, file ending, function): cumulative time of each, the parts of a frame.
PARTS = (
    ("PNG decoding (cv2.imdecode)", "~", "imdecode"),
    ("dense correction search", "dense.py", "__call__"),
    ("map tiles cut", "tile_cache.py", "around"),
    ("validation of ground truth and prediction", "validator.py", "validate"),
    ("the map raster they share (FrameValidator.map_view)", "validator.py", "map_view"),
    ("file checks (check_frame)", "checks.py", "check_frame"),
)

#: (label, owner, attribute): the parts ``--plain`` times (nested: the validations hold the attribution's view).
PLAIN = (
    ("PNG decoding (read_label_png)", study_frame, "read_label_png"),
    ("dense correction search", DenseSearch, "__call__"),
    ("map tiles cut", TileCache, "around"),
    ("validation of ground truth and prediction", FrameValidator, "validate"),
    ("  of it the attribution's tile raster view", TileRasters, "view"),
    ("the map raster they share (FrameValidator.map_view)", FrameValidator, "map_view"),
    ("file checks (check_frame)", study_frame, "check_frame"),
)


def _timed(spent: dict[str, float], label: str, call: Callable) -> Callable:
    def timed(*args, **kwargs):  # type: ignore[no-untyped-def]
        start = time.thread_time()
        try:
            return call(*args, **kwargs)
        finally:
            spent[label] += time.thread_time() - start

    return timed


def plain(context_for: Callable, tasks: list, views: dict) -> dict:
    """Each pass three times in a fresh context, its parts' thread CPU a frame printed; the first pass's views."""
    spent: dict[str, float] = defaultdict(float)
    for label, owner, attribute in PLAIN:
        if hasattr(owner, attribute):
            setattr(owner, attribute, _timed(spent, label, getattr(owner, attribute)))
    for name in ("first pass (files)", "second pass (views)"):
        for _ in range(3):
            context = context_for()
            context.measure(*tasks[-1], views.get(tasks[-1][0].name))  # warp tables and first tile outside
            spent.clear()
            start = time.thread_time()
            kept = {f.name: context.measure(f, p, views.get(f.name))[1] for f, p in tasks}
            cpu = 1e3 * (time.thread_time() - start) / len(tasks)
            parts = ", ".join(f"{label.strip()} {1e3 * spent[label] / len(tasks):.2f}" for label, _, _ in PLAIN)
            print(f"{name}: {cpu:.1f} ms thread CPU a frame; {parts}")
        views = {k: v for k, v in kept.items() if v is not None}
    return views


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/mapval_study_bench"))
    parser.add_argument("--frames", type=int, default=36)
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument(
        "--edge-tolerance", type=float, default=0.0, help="map-edge tolerance, m (mapval study's default: 1)"
    )
    parser.add_argument("--plain", action="store_true", help="time the parts without the profiler")
    args = parser.parse_args()
    root, study_map = args.data / "full", args.data / "generated" / "map.osm.pbf"
    if not study_map.exists():
        parser.error(f"no frames in {args.data}: run bench/study_bench.py first")
    cv2.setNumThreads(1)
    predictions = find_predictions(root / "predictions")
    tasks = [(f, str(predictions[f.name])) for f in select_frames(root, ["val"], None)[: args.frames]]
    config = StudyConfig(root, root / "predictions", (study_map,), edge_tolerance=args.edge_tolerance)
    views: dict = {}
    if args.plain:
        plain(lambda: study_frame.StudyContext(config), tasks, views)
        return 0
    for name in ("first pass (files)", "second pass (views)"):
        context = study_frame.StudyContext(config)
        context.measure(*tasks[-1], views.get(tasks[-1][0].name))  # warp tables and first tile outside the profile
        profile = cProfile.Profile(time.process_time)
        start = time.process_time()
        profile.enable()
        kept = {f.name: context.measure(f, p, views.get(f.name))[1] for f, p in tasks}
        profile.disable()
        cpu = 1e3 * (time.process_time() - start) / len(tasks)
        views = {k: v for k, v in kept.items() if v is not None}
        stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
        print(f"{name}: {cpu:.1f} ms CPU a frame ({len(tasks)} frames)")
        top = sorted(stats.items(), key=lambda kv: -kv[1][2])[: args.top]
        for (file, line, function), (_, calls, own, _cum, _) in top:
            where = function if file == "~" else f"{Path(file).name}:{line}({function})"
            print(f"  {1e3 * own / len(tasks):6.2f} ms  {calls / len(tasks):6.1f} calls  {where}")
        for label, ending, function in PARTS:
            cum = sum(v[3] for k, v in stats.items() if k[0].endswith(ending) and function in k[2])
            print(f"  {1e3 * cum / len(tasks):6.1f} ms  {label}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
