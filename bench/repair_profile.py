"""The map repair's CPU in a study: ``repair_map`` and its ground-truth cells (``_cells``), thread CPU clock.

    python bench/repair_profile.py [--data /tmp/mapval_study_bench] [--tree small] [--out /tmp/repair_profile]
                                   [--repeat 0] [--cprofile 0]
    python bench/repair_profile.py --dataset /tmp/repair_bench/learn360_gps5 [--repeat 3] [--cprofile 12]

``mapval study --workers 1`` on a tree ``bench/study_bench.py`` made (run it
first; ``--data`` is its work folder, ``--tree`` its ``small`` or ``full`` tree):
full-size frames, the repair serial in the command's process; or with
``--dataset`` on a drive ``bench/repair_bench.py`` generated (its map the one
the drive was synthesized over). Prints the CPU of
the repair and of its ``_cells`` (ms, and ms a studied frame). With
``--repeat N`` the repair runs N times more on the same inputs (into
``--out``/``repeat``) and the least and the median of those N are printed too:
on a shared machine one run's CPU varies by tens of percent, the least of
several far less. ``--cprofile N``: the top N functions of one more run by own
CPU (cProfile on the process's CPU clock), ms a frame. Compare two versions by running this from each, alternately
(the script imports the version it lies in).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import shutil
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mapval_ros.cli import main  # noqa: E402
from mapval_ros.study import repair, run  # noqa: E402
from mapval_ros.synth.truth import read_truth  # noqa: E402

spent: dict[str, float] = {}
calls: dict[str, tuple] = {}


def _timed(name: str, f: Callable) -> Callable:
    def timed(*args, **kwargs):
        calls[name] = (args, kwargs)
        start = time.thread_time()
        try:
            return f(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.thread_time() - start

    return timed


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/mapval_study_bench"))
    parser.add_argument("--tree", choices=("small", "full"), default="small")
    parser.add_argument("--out", type=Path, default=Path("/tmp/repair_profile"))
    parser.add_argument("--dataset", type=Path, help="a drive of bench/repair_bench.py instead of --data/--tree")
    parser.add_argument("--repeat", type=int, default=0, help="runs of the repair again on the same inputs")
    parser.add_argument("--cprofile", type=int, default=0, help="the top N functions of one more run, own CPU")
    args = parser.parse_args()
    run.repair_map = _timed("repair_map", run.repair_map)  # run_study calls it by this name
    repair._cells = _timed("_cells", repair._cells)
    shutil.rmtree(args.out, ignore_errors=True)
    tree = args.dataset or args.data / args.tree
    map_file = next(iter(read_truth(tree).values()))["map"] if args.dataset else args.data / "generated" / "map.osm.pbf"
    study = ["study", "--dataset", str(tree), "--split", "val", "--map", str(map_file), "--predictions",
             str(tree / "predictions"), "--out", str(args.out), "--workers", "1", "--examples", "0"]  # fmt: skip
    if main(study) != 0:
        sys.exit("the study failed")
    frames = json.loads((args.out / "summary.json").read_text())["repair"]["frames"]
    for name, seconds in spent.items():
        print(f"{name}: {seconds * 1e3:.0f} ms CPU, {seconds * 1e3 / frames:.1f} ms a frame ({frames} frames)")
    if args.repeat > 0:
        config, refs, records, views, _ = calls["repair_map"][0]
        (args.out / "repeat").mkdir()
        again = []
        for _ in range(args.repeat):
            start = time.thread_time()
            repair.repair_map(config, refs, records, views, args.out / "repeat")
            again.append(time.thread_time() - start)
        least, median = min(again) * 1e3, statistics.median(again) * 1e3
        print(f"repair_map again ×{args.repeat}: least {least:.0f} ms ({least / frames:.1f} a frame), ", end="")
        print(f"median {median:.0f} ms")
    if args.cprofile > 0:
        config, refs, records, views, _ = calls["repair_map"][0]
        (args.out / "profiled").mkdir()
        profile = cProfile.Profile(time.process_time)
        profile.runcall(repair.repair_map, config, refs, records, views, args.out / "profiled")
        stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
        top = sorted(stats.items(), key=lambda item: -item[1][2])[: args.cprofile]
        for (file, line, name), (_, calls_, own, total, _) in top:
            where = f"{Path(file).stem}.{name}" if line else name
            print(
                f"{own * 1e3 / frames:6.2f} ms a frame own, {total * 1e3 / frames:6.2f} total, {calls_:6d} calls",
                where,
            )
