"""``mapval study`` throughput on full-size (2048×1024) generated frames: frames/s and the time for the paper's 3475.

    python bench/study_bench.py [--map OSM] [--frames 16] [--copies 8] [--workers 1 2] [--executor process]
                                [--data DIR] [--seed 1]

Frames: ``--frames`` distinct frames from ``mapval synth`` at 2048×1024 on a real
extract, with the map error of real OSM (lateral shift σ 0.8 m, widths ×0.75–1.3,
a third of the service roads unmapped) and GPS noise σ 5 m / 4°, predictions with
injected errors. Ray casting a full-size frame takes seconds, so each frame is
then hard-linked under ``--copies`` sequence numbers: every copy is read, decoded,
corrected and validated again like any frame (the study caches nothing by
content). Copies are studied in name order, which cycles through the distinct
poses: more places than the study's held tiles (``study.tiles.KEEP``) and the
attribution's rasters, so each frame cuts its tile again, as frames far apart
do, not as a drive's neighbouring frames do.

Two runs of the whole study (correction and map repair included, figures and
report at the end), per worker count, on ``--executor`` (``dask``: a local
cluster): on a tenth of the frames (at least 3 copies of each, so that both
draw the same example panels) and on all, each a fresh process. The marginal
rate (extra frames / extra time) is the per-frame throughput; what the small run
takes beyond its frames is the fixed cost (start-up, pool, map, repair, figures),
and the projection for 3475 frames is fixed + 3475 / rate. The same from CPU time
(the command and the workers it waits for): CPU a frame and fixed CPU, and what
they take on free cores; and the workers' share (all but the command's own
process: on ``dask`` its scheduler and nannies are the command's), a frame and
in the full run. The load average is printed: on a shared machine the
neighbours' work is in every wall figure. ``--no-repair`` studies without the map repair (one pass over
the frames, on the given map): what the repair and its second pass cost is the difference.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OSM = ROOT.parent / "shared" / "data" / "osm"
PAPER_FRAMES = 3475
#: Example panels per error type (the study's default), and the small run's fewest copies of each frame: with
#: that many both runs draw the same panels (~1.4 s CPU each at full size), a fixed cost and not a frame's.
EXAMPLES = 3
LAYOUT = ("leftImg8bit", "gtFine", "camera", "vehicle", "predictions")


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


#: ``python -m mapval_ros`` that writes its own process's CPU time, at exit, to the file named first.
OWN_CPU = (
    "import atexit, resource, runpy, sys\n"
    "out = sys.argv.pop(1)\n"
    "own = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])\n"
    "atexit.register(lambda: open(out, 'w').write(repr(own())))\n"
    "runpy.run_module('mapval_ros', run_name='__main__', alter_sys=True)"
)


def mapval(*args: str) -> tuple[float, float, float]:
    """Wall time, CPU time (the command and its workers, which it waits for) and the workers' share of it (all
    but the command's own process) of one ``mapval`` run."""
    start, cpu = time.perf_counter(), _children_cpu()
    with tempfile.NamedTemporaryFile("r", suffix=".cpu") as own:
        command = [sys.executable, "-c", OWN_CPU, own.name, *args]
        subprocess.run(command, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        total = _children_cpu() - cpu
        return time.perf_counter() - start, total, total - float(own.read())


def study_args(tree: Path, out: Path, workers: int) -> list[str]:
    """``mapval study`` of one of this bench's trees (``<data>/<name>``) on the map generated beside them."""
    return ["study", "--dataset", str(tree), "--split", "val", "--map", str(tree.parent / "generated" / "map.osm.pbf"),
            "--predictions", str(tree / "predictions"), "--out", str(out), "--workers", str(workers)]  # fmt: skip


def replicate(source: Path, target: Path, copies: int, frames: int) -> int:
    """A tree of the first ``frames`` × ``copies`` frames, copy k of frame i named with sequence i + k·1000."""
    if target.exists():
        shutil.rmtree(target)
    count = 0
    for path in sorted(source.rglob("*_000019_*")):
        rel = path.relative_to(source)
        if rel.parts[0] not in LAYOUT:
            continue
        city, seq, rest = path.name.split("_", 2)
        if int(seq) >= frames:
            continue
        for k in range(copies):
            out = target / rel.parent / f"{city}_{int(seq) + 1000 * k:06d}_{rest}"
            out.parent.mkdir(parents=True, exist_ok=True)
            os.link(path, out)
            count += rel.parts[0] == "gtFine" and rest.endswith("labelIds.png")
    return count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, default=OSM / "darmstadt-komponistenviertel.osm.pbf")
    parser.add_argument("--frames", type=int, default=16, help="distinct full-size frames to generate")
    parser.add_argument("--copies", type=int, default=8, help="names each frame is studied under")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--executor", choices=("process", "dask"), default="process")
    parser.add_argument(
        "--data",
        type=Path,
        default=Path("/tmp/mapval_study_bench"),
        help="work folder; the generated frames are kept there and reused",
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--no-repair", action="store_true", help="pass --no-repair to the study: one pass, on the given map only"
    )
    args = parser.parse_args()

    generated = args.data / "generated"
    truth = generated / "synth_truth.json"
    if not truth.exists():
        print(f"generating {args.frames} frames of 2048x1024 (load {load()}) ...", flush=True)
        took = mapval(
            "synth",
            "--map",
            str(args.map),
            "--out",
            str(generated),
            "--frames",
            str(args.frames),
            "--seed",
            str(args.seed),
            "--gps-noise",
            "5",
            "--heading-noise",
            "4",
            "--map-shift",
            "0.8",
            "--map-width",
            "0.75,1.3",
            "--unmapped-service",
            "0.33",
            "--errors",
            "fp:12x4,none,fn:12x4,none",
        )
        print(f"  {took[0]:.0f} s")
    small_n = max(EXAMPLES, args.copies // 10)
    if args.copies <= small_n:
        parser.error(f"--copies must be more than {small_n} (the small run's copies)")
    trees = {}
    for name, copies in (("small", small_n), ("full", args.copies)):
        trees[name] = (args.data / name, replicate(generated, args.data / name, copies, args.frames))
    print(f"study frames: {trees['small'][1]} (small run), {trees['full'][1]} (full run); load {load()}")
    for workers in args.workers:
        wall, cpu, workers_cpu = {}, {}, {}
        for name, (tree, _count) in trees.items():
            out = args.data / f"report_{name}_{workers}"
            shutil.rmtree(out, ignore_errors=True)
            repair = ["--no-repair"] if args.no_repair else []
            wall[name], cpu[name], workers_cpu[name] = mapval(
                *study_args(tree, out, workers), "--executor", args.executor, *repair
            )
        n_small, n_full = trees["small"][1], trees["full"][1]
        rate = (n_full - n_small) / max(wall["full"] - wall["small"], 1e-9)
        fixed = wall["full"] - n_full / rate
        cpu_frame = (cpu["full"] - cpu["small"]) / (n_full - n_small)
        cpu_fixed = cpu["full"] - n_full * cpu_frame
        workers_frame = (workers_cpu["full"] - workers_cpu["small"]) / (n_full - n_small)
        print(
            f"{args.executor} workers {workers}: {n_small} frames {wall['small']:.1f} s, "
            f"{n_full} frames {wall['full']:.1f} s wall; "
            f"{rate:.2f} frames/s marginal, fixed {fixed:.1f} s; {PAPER_FRAMES} frames: "
            f"{(fixed + PAPER_FRAMES / rate) / 60:.1f} min wall at this load. CPU {1e3 * cpu_frame:.0f} ms a frame, "
            f"{cpu_fixed:.1f} s fixed: {PAPER_FRAMES} frames on {workers} free core(s) "
            f"{(cpu_fixed + PAPER_FRAMES * cpu_frame / workers) / 60:.1f} min; the workers' CPU "
            f"{1e3 * workers_frame:.0f} ms a frame, {workers_cpu['full']:.1f} s in the full run (load {load()})",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
