"""The study's map repair on two drives over one erroneous world: what it recovers, and what it buys on a new drive.

Two drives (``mapval synth``, the same ``--world-seed``, another ``--seed`` each) over the real Komponistenviertel
extract, whose world differs from the map as OSM does (shifts σ 0.8 m, widths ×0.75–1.3, a share of the service
roads unmapped). The study learns the repair from the first drive; printed:

- the ground truth's dice at the *true* pose on the given and on the repaired map, for both drives (the second drive
  was not seen by the repair);
- the repaired ways' widths and offsets against the world's (rms error before and after);
- the repair's wall and CPU time against one study pass over the same frames (a relative figure: the machine is shared);
- with ``--ceiling``, the apply drive on the given map with one cause of its error put right from the world's own draws
  (widths, offsets, the unmapped roads): what each cause costs, and what a perfect repair would reach.

    python bench/repair_bench.py --data /tmp/repair_bench [--gps-noise 5] [--learn 90] [--apply 60] \
        [--world-seed 11] [--ceiling] [--true-poses [--pose-sigma 0.05]]

With ``--true-poses`` the learn drive is studied at its true poses (``--poses`` from the synth truth: a vehicle with
RTK or a localization stack) instead of corrected, with ``--pose-sigma`` passed on (the repair anchored at those poses
rather than at the GPS fixes).

The drives are generated into ``--data`` once (a few minutes) and reused; a drive's folder names its frame count, so
another ``--learn`` or ``--apply`` generates its own.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from calibration_bench import true_poses

from mapval_ros.cli import main
from mapval_ros.dataset import read_label_png
from mapval_ros.dataset.caches import ValidatorCache
from mapval_ros.geo import GeoPose
from mapval_ros.map import open_map
from mapval_ros.map.roads import RoadArrays, build_tile
from mapval_ros.map.tile import MapTile
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.map_error import MapDistortion
from mapval_ros.synth.truth import read_truth
from mapval_ros.synth.world_ways import WorldWays, world_ways
from mapval_ros.validation.bev import BevGrid
from mapval_ros.validation.camera import CameraModel

EXTRACT = (
    Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
)
ERROR = MapDistortion(0.8, (0.75, 1.3), 0.1)
WORLD_SEED = 11
#: The tile the true-pose dice is taken on (m): the BEV grid's farthest corner is within 45 m.
TILE_M = 120.0


def _drive(root: Path, seed: int, world_seed: int, frames: int, gps: float, heading: float) -> Path:
    if not (root / "synth_truth.json").is_file():
        synthesize(root, EXTRACT, frames=frames, seed=seed, world_seed=world_seed, gps_noise_m=gps,
                   heading_noise_deg=heading, size=(256, 128), errors="fp:12x4,none,fn:12x4,none",
                   map_error=ERROR)  # fmt: skip
    return root


def true_pose_dice(root: Path, tile_at: Callable[[float, float], MapTile]) -> np.ndarray:
    """Each frame's ground truth against the map ``tile_at(lat, lon)`` gives, at its true pose (the generator's)."""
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
        dice.append(validator.validate(labels, tile_at(pose.lat, pose.lon), pose).metrics.dice)
    return np.array(dice)


def _file(path: Path) -> Callable[[float, float], MapTile]:
    source = open_map(path)
    return lambda lat, lon: source.tile(lat, lon, TILE_M)


def _arrays(roads: RoadArrays) -> Callable[[float, float], MapTile]:
    return lambda lat, lon: build_tile(roads, lat, lon, TILE_M)


def ceilings(world: WorldWays) -> dict[str, RoadArrays]:
    """Maps with the world's own errors put right, one cause at a time: what each cause costs the dice."""
    m, w = world.map_roads, world.world_roads
    mapped = np.flatnonzero(~np.isin(m.way_id, sorted(world.unmapped)))
    areas = np.arange(m.n_areas)
    return {
        "the world's widths": replace(m, width=w.width).subset(mapped, areas),
        "the world's offsets": replace(m, lonlat=w.lonlat).subset(mapped, areas),
        "the world's widths and offsets": w.subset(mapped, areas),
        "the unmapped roads added": m,
        "the world itself (all three)": w,
    }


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
    parser.add_argument("--world-seed", type=int, default=WORLD_SEED, help="another world over the same extract")
    parser.add_argument("--ceiling", action="store_true", help="also the apply drive on maps with causes put right")
    parser.add_argument("--true-poses", action="store_true", help="study the learn drive at its true poses")
    parser.add_argument("--pose-sigma", type=float, help="with --true-poses: the study's --pose-sigma (m)")
    args = parser.parse_args()
    tag = f"gps{args.gps_noise:g}" + ("" if args.world_seed == WORLD_SEED else f"_world{args.world_seed}")
    learn_name = f"learn{args.learn}_{tag}"
    learn = _drive(args.data / learn_name, 1, args.world_seed, args.learn, args.gps_noise, args.heading_noise)
    apply = _drive(args.data / f"apply{args.apply}_{tag}", 2, args.world_seed, args.apply, args.gps_noise,
                   args.heading_noise)  # fmt: skip
    map_file = Path(next(iter(read_truth(learn).values()))["map"])
    tag += f"_learn{args.learn}"
    poses: list[str] = []
    if args.true_poses:
        poses = ["--poses", str(true_poses(learn, args.data / f"{learn_name}_true_poses.csv"))]
        poses += ["--pose-sigma", str(args.pose_sigma)] if args.pose_sigma is not None else []
        tag += "_true" + (f"_sigma{args.pose_sigma:g}" if args.pose_sigma is not None else "")
    timings = {}
    for name, extra in (("given", ["--no-repair", *poses]), ("repaired", poses)):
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
        a, b = true_pose_dice(root, _file(map_file)), true_pose_dice(root, _file(repaired))
        print(
            f"{name}: true-pose dice of the ground truth: given map {np.nanmean(a):.3f} ± {np.nanstd(a):.3f} "
            f"(median {np.nanmedian(a):.3f}), repaired {np.nanmean(b):.3f} ± {np.nanstd(b):.3f} "
            f"(median {np.nanmedian(b):.3f})"
        )
    world = world_ways(EXTRACT, ERROR, args.world_seed)
    with (report / "map_changes.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["change"] != "added"]
    added = sum(1 for _ in csv.DictReader((report / "map_changes.csv").open())) - len(rows)
    ids = [int(r["way_id"]) for r in rows]
    shift, width, mapped = (np.array([table[i] for i in ids]) for table in (world.shift, world.world_width,
                                                                             world.map_width))  # fmt: skip
    offset = np.array([float(r["offset_m"]) for r in rows])
    after = np.array([float(r["width_after_m"]) for r in rows])
    frames = np.array([int(r["frames"]) for r in rows])
    print(
        f"{len(rows)} ways changed ({np.count_nonzero(offset)} offsets), {added} added; width error rms "
        f"{_rms(mapped - width):.2f} m → {_rms(after - width):.2f} m, "
        f"offset error rms {_rms(shift):.2f} m → {_rms(offset - shift):.2f} m; "
        f"frames per changed way median {np.median(frames) if len(frames) else float('nan'):g}"
    )
    if args.ceiling:
        for name, roads in ceilings(world).items():
            dice = true_pose_dice(apply, _arrays(roads))
            print(f"apply drive on the given map with {name}: {np.nanmean(dice):.3f} (median {np.nanmedian(dice):.3f})")


if __name__ == "__main__":
    main_bench()
