"""The study's map repair on two drives over one erroneous world: what it recovers, and what it buys on a new drive.

Two drives (``mapval synth``, the same ``--world-seed``, another ``--seed`` each) over the real Komponistenviertel
extract, whose world differs from the map as OSM does (shifts σ 0.8 m, widths ×0.75–1.3, a share of the service
roads unmapped). The study learns the repair from the first drive; printed:

- the ground truth's dice at the *true* pose on the given and on the repaired map, for both drives (the second drive
  was not seen by the repair);
- the repaired ways' widths and offsets against the world's (rms error before and after);
- the repair's wall and CPU time against one study pass over the same frames (a relative figure: the machine is shared).

    python bench/repair_bench.py --data /tmp/repair_bench [--gps-noise 5] [--learn 90] [--apply 60]

The drives are generated into ``--data`` once (a few minutes) and reused.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import time
from pathlib import Path

import numpy as np

from mapval_ros.cli import main
from mapval_ros.dataset import read_label_png
from mapval_ros.dataset.caches import ValidatorCache
from mapval_ros.geo import GeoPose, LocalFrame
from mapval_ros.map import open_map
from mapval_ros.map.roads import search_box
from mapval_ros.synth.generate import _whole_map_circle
from mapval_ros.synth.map_error import MapError
from mapval_ros.synth.truth import read_truth
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.camera import CameraModel

EXTRACT = (
    Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
)
ERROR = MapError(0.8, (0.75, 1.3), 0.1)
WORLD_SEED = 11


def _drive(root: Path, seed: int, frames: int, gps: float, heading: float) -> Path:
    if not (root / "synth_truth.json").is_file():
        args = ["synth", "--map", str(EXTRACT), "--out", str(root), "--frames", str(frames), "--size", "256x128"]
        args += ["--seed", str(seed), "--world-seed", str(WORLD_SEED), "--gps-noise", str(gps)]
        args += ["--heading-noise", str(heading), "--map-shift", "0.8", "--map-width", "0.75,1.3"]
        args += ["--unmapped-service", "0.1", "--errors", "fp:12x4,none,fn:12x4,none"]
        assert main(args) == 0
    return root


def true_pose_dice(root: Path, map_path: Path) -> np.ndarray:
    """Each frame's ground truth against ``map_path`` at its true pose (the generator's)."""
    source = open_map(map_path)
    validators = ValidatorCache(BevGrid(), None, "ground")
    dice = []
    for name, t in sorted(read_truth(root).items()):
        ref = next((root / "gtFine").rglob(f"{name}_gtFine_labelIds.png"))
        labels = read_label_png(ref, "labelIds")
        camera = next((root / "camera").rglob(f"{name}_camera.json"))
        validator = validators.get(
            CameraModel.from_json(json.loads(camera.read_text())), (labels.shape[1], labels.shape[0])
        )
        pose = GeoPose.from_compass(t["true_lat"], t["true_lon"], t["true_heading_deg"])
        dice.append(validator.validate(labels, source.tile(pose.lat, pose.lon, 120.0), pose).metrics.dice)
    return np.array(dice)


def world_ways() -> dict[int, tuple[float, float, float]]:
    """Per way: the world's lateral shift (left +), its width, the map's width (the generator's own draws)."""
    source = open_map(EXTRACT)
    lat0, lon0, radius = _whole_map_circle(source)
    roads = source.candidates(search_box(lat0, lon0, radius + 0.5 * source.max_width))
    frame = LocalFrame(lat0, lon0)
    world, _ = ERROR.perturb(roads, frame, np.random.default_rng([WORLD_SEED, 1 << 20]))
    mx, my = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
    wx, wy = frame.to_local(world.lonlat[:, 1], world.lonlat[:, 0])
    out = {}
    for k in range(len(roads)):
        a = roads.offsets[k]
        step = np.array([mx[a + 1] - mx[a], my[a + 1] - my[a]])
        left = np.array([-step[1], step[0]]) / np.hypot(*step)
        out[int(roads.way_id[k])] = (
            float(np.dot([wx[a] - mx[a], wy[a] - my[a]], left)),
            world.width[k],
            roads.width[k],
        )
    return out


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main_bench() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--gps-noise", type=float, default=5.0)
    parser.add_argument("--heading-noise", type=float, default=4.0)
    parser.add_argument("--learn", type=int, default=90)
    parser.add_argument("--apply", type=int, default=60)
    args = parser.parse_args()
    tag = f"gps{args.gps_noise:g}"
    learn = _drive(args.data / f"learn_{tag}", 1, args.learn, args.gps_noise, args.heading_noise)
    apply = _drive(args.data / f"apply_{tag}", 2, args.apply, args.gps_noise, args.heading_noise)
    map_file = Path(next(iter(read_truth(learn).values()))["map"])
    timings = {}
    for name, extra in (("given", ["--no-repair"]), ("repaired", [])):
        out = args.data / f"report_{tag}_{name}"
        if out.exists():
            for p in sorted(out.rglob("*"), reverse=True):
                p.unlink() if p.is_file() or p.is_symlink() else p.rmdir()
            out.rmdir()
        wall, cpu = time.perf_counter(), _cpu()
        study = ["study", "--dataset", str(learn), "--split", "val", "--map", str(map_file), "--predictions"]
        study += [str(learn / "predictions"), "--out", str(out), "--workers", "1", "--examples", "0", *extra]
        assert main(study) == 0
        timings[name] = (time.perf_counter() - wall, _cpu() - cpu)
    report = args.data / f"report_{tag}_repaired"
    repaired = report / "repaired.osm"
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    (gw, gc), (rw, rc) = timings["given"], timings["repaired"]
    print(
        f"study on {args.learn} frames: --no-repair {gw:.1f} s wall / {gc:.1f} s CPU; with the repair {rw:.1f} s / "
        f"{rc:.1f} s (repair + second pass: +{rw - gw:.1f} s wall, +{rc - gc:.1f} s CPU)"
    )
    for name, root in (("learn drive", learn), ("apply drive", apply)):
        a, b = true_pose_dice(root, map_file), true_pose_dice(root, repaired)
        print(
            f"{name}: true-pose dice of the ground truth: given map {np.nanmean(a):.3f} ± {np.nanstd(a):.3f} "
            f"(median {np.nanmedian(a):.3f}), repaired {np.nanmean(b):.3f} ± {np.nanstd(b):.3f} "
            f"(median {np.nanmedian(b):.3f})"
        )
    world = world_ways()
    with (report / "map_changes.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["change"] != "added"]
    added = sum(1 for _ in csv.DictReader((report / "map_changes.csv").open())) - len(rows)
    shift, width, mapped = (np.array([world[int(r["way_id"])][i] for r in rows]) for i in range(3))
    offset = np.array([float(r["offset_m"]) for r in rows])
    after = np.array([float(r["width_after_m"]) for r in rows])
    print(
        f"{len(rows)} ways changed, {added} added; width error rms {_rms(mapped - width):.2f} m → "
        f"{_rms(after - width):.2f} m, "
        f"offset error rms {_rms(shift):.2f} m → {_rms(offset - shift):.2f} m"
    )


if __name__ == "__main__":
    main_bench()
