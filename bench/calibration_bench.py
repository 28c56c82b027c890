"""Alarms on a second drive with what the study learnt on the first: the paper's thresholds, the calibrated ones,
and calibrated plus map repair (issue 21).

Two drives over one erroneous world (`mapval synth --world-seed`, another `--seed` each). The learn drive is
studied three ways; each study's thresholds.yaml (and, with repair, its repaired.osm) then judges the apply
drive (`mapval study --thresholds`). Per drive and column: visible injected errors reported with their type,
clean frames reported, and a perfect segmentation's dice at the true pose on the map it is judged on.

    python bench/calibration_bench.py [--learn-frames 40] [--apply-frames 40] [--out /tmp/calib_bench]
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mapval_ros.dataset import CityscapesDataset, check_frame, read_label_png
from mapval_ros.dataset.caches import ValidatorCache
from mapval_ros.geo import GeoPose
from mapval_ros.map import open_map
from mapval_ros.synth.truth import read_truth
from mapval_ros.validation.bev import BevGrid

EXTRACT = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
WORLD = ["--map-shift", "0.8", "--map-width", "0.75,1.3", "--unmapped-service", "0.1"]
SCHEDULE = "fp:12x4,none,fn:12x4,none"
#: An injected error counts as visible from this much wrong ground in view (m²).
VISIBLE_M2 = 5.0


def mapval(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "mapval_ros", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"mapval {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout


def synth(out: Path, frames: int, seed: int, size: str) -> None:
    mapval("synth", "--map", str(EXTRACT), "--out", str(out), "--frames", str(frames), "--size", size,
           "--seed", str(seed), "--world-seed", "5", "--gps-noise", "5", "--heading-noise", "4",
           "--errors", SCHEDULE, *WORLD)  # fmt: skip


def study(drive: Path, out: Path, *extra: str) -> None:
    mapval("study", "--dataset", str(drive), "--split", "val", "--map", str(map_of(drive)), "--predictions",
           str(drive / "predictions"), "--out", str(out), "--workers", "1", "--examples", "0", *extra)  # fmt: skip


def map_of(drive: Path) -> Path:
    return Path(next(iter(read_truth(drive).values()))["map"])


def scores(report: Path, drive: Path) -> tuple[str, str]:
    """(visible injected errors reported with their type, clean frames reported) over the studied frames."""
    truth = read_truth(drive)
    with (report / "frames.csv").open(newline="") as f:
        rows = {r["frame"]: r for r in csv.DictReader(f) if r["dropped"] == "no"}
    typed = errors = clean = clean_reported = 0
    for name, row in rows.items():
        injected = [e for e in truth[name]["errors"] if e["area_m2"] >= VISIBLE_M2]
        if injected:
            errors += 1
            typed += row["reported"] in (injected[0]["kind"], "fp+fn")
        elif truth[name]["scheduled_error"] == "none":
            clean += 1
            clean_reported += row["reported"] != "none"
    return f"{typed}/{errors}", f"{clean_reported}/{clean}"


def true_pose_dice(drive: Path, map_path: Path) -> float:
    """Mean dice of the ground truth at the true pose against ``map_path``: how well the map fits the world."""
    source, validators = open_map(map_path), ValidatorCache(BevGrid(), None, "ground")
    truth, dice = read_truth(drive), []
    for frame in CityscapesDataset(drive).frames("val"):
        t = truth[frame.name]
        pose = GeoPose.from_compass(t["true_lat"], t["true_lon"], t["true_heading_deg"])
        assert frame.label_ids is not None
        gt = read_label_png(frame.label_ids, "labelIds")
        validator = validators.get(check_frame(frame).camera, (gt.shape[1], gt.shape[0]))
        dice.append(validator.bev_frame(gt).dice(validator.map_road(source.tile(pose.lat, pose.lon, 150.0), pose)))
    return float(np.nanmean(dice))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learn-frames", type=int, default=40)
    parser.add_argument("--apply-frames", type=int, default=40)
    parser.add_argument("--size", default="256x128")
    parser.add_argument("--out", type=Path, default=Path("/tmp/calib_bench"))
    args = parser.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    start = time.monotonic()
    learn, apply = args.out / "learn", args.out / "apply"
    synth(learn, args.learn_frames, 21, args.size)
    synth(apply, args.apply_frames, 22, args.size)
    repair = "--no-repair" in mapval("study", "--help")
    columns = {"paper": ["--thresholds-from", "paper"], "calibrated": [], "calibrated + repair": []}
    if repair:
        columns["paper"].append("--no-repair")
        columns["calibrated"].append("--no-repair")
    rows = []
    for name, extra in columns.items():
        if name.endswith("repair") and not repair:
            rows.append((name, "unavailable: mapval study has no map repair (--no-repair) yet", "", "", "", ""))
            continue
        learnt = args.out / f"learn_{name.replace(' + ', '_')}"
        study(learn, learnt, *extra)
        judged_map = learnt / "repaired.osm" if name.endswith("repair") else map_of(apply)
        judged = args.out / f"apply_{name.replace(' + ', '_')}"
        mapval("study", "--dataset", str(apply), "--split", "val", "--map", str(judged_map), "--predictions",
               str(apply / "predictions"), "--out", str(judged), "--workers", "1", "--examples", "0",
               "--thresholds", str(learnt / "thresholds.yaml"), *(["--no-repair"] if repair else []))  # fmt: skip
        dice = f"{true_pose_dice(apply, map_of(apply)):.3f} → {true_pose_dice(apply, judged_map):.3f}"
        rows.append((name, *scores(learnt, learn), *scores(judged, apply), dice))
    print(f"learn drive {args.learn_frames} frames (seed 21), apply drive {args.apply_frames} (seed 22), one world "
          f"(world seed 5: {' '.join(WORLD)}), GPS 5 m / 4°, {args.size}, errors {SCHEDULE}")  # fmt: skip
    print("| thresholds | learn: errors typed | learn: clean reported | apply: errors typed | apply: clean reported "
          "| apply: true-pose dice, given → judged map |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print(f"{time.monotonic() - start:.0f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
