"""Alarms on a second drive with the thresholds (and map repair) the study learnt on the first (issue 21).

Per world seed, two drives over one erroneous world (`mapval synth --world-seed W`, `--seed 4W+1` to learn,
`4W+2` to apply). The learn drive is studied as given (`--no-repair`) and with the default map repair; each
study's thresholds.yaml (and, with repair, its repaired.osm) judges the apply drive (`mapval study --thresholds`).
Beside the written thresholds, the rule before this one is judged, from the learn study's frames.jsonl (at most
⌊rate·n⌋ of the learn frames alarm, a common count per metric; with repair, on the frames judged on maps repaired
without them, as the study now fits). Counts pooled over the worlds:
visible injected errors reported with their type, clean frames reported, and the ground truth of every apply
frame alarmed on (a perfect segmentation: the same rate as clean frames, on twice the frames); 90 % Clopper-Pearson
intervals.

Beside them, the oracle: the IoS/IoM pair chosen on the apply drive itself that types the most errors with at most
5 % of its ground truths alarmed, the bound no calibration can beat on that drive.

    python bench/calibration_bench.py [--worlds 5,6,7,8] [--learn-frames 80] [--apply-frames 100] [--out DIR]
    python bench/calibration_bench.py --edge-tolerance 0.5 ...  # learn with this map-edge tolerance (m; 0: the paper's)
    python bench/calibration_bench.py --coverage-radius 6 ...   # learn with this coverage radius (m; the node's 15)
    python bench/calibration_bench.py --rescore ...  # the same scores from the studies already in --out
    python bench/calibration_bench.py --true-poses [--pose-sigma 0.05] ...  # a vehicle with a precise pose

With ``--true-poses`` both drives are studied at their true poses (the synth truth, ``--poses``) instead of
corrected: a vehicle with RTK or a localization stack, calibrated at the pose its node will run at; ``--pose-sigma``
is passed to the learn studies (their map repair anchored at the poses, not at the 5 m GPS fixes).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mapval_ros.map.coverage import COVERAGE_RADIUS_M
from mapval_ros.study.calibration import (
    ALARM_METRICS,
    DEFAULT_RATE,
    joint_share,
    order_threshold,
    upper_rate,
)
from mapval_ros.study.classify import BOTH, NONE, node_types
from mapval_ros.study.threshold_sets import read_thresholds
from mapval_ros.study.thresholds import ThresholdSet
from mapval_ros.synth.truth import read_truth

EXTRACT = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
WORLD = ["--map-shift", "0.8", "--map-width", "0.75,1.3", "--unmapped-service", "0.1"]
SCHEDULE = "fp:12x4,none,fn:12x4,none"
#: An injected error counts as visible from this much wrong ground in view (m²).
VISIBLE_M2 = 5.0
#: The counters of one (world, thresholds) cell, pooled over the worlds.
COUNTS = ("typed", "errors", "clean_reported", "clean", "gt_alarms", "gt_frames")


def mapval(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "mapval_ros", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"mapval {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout


def synth(out: Path, frames: int, seed: int, world: int, size: str) -> None:
    mapval("synth", "--map", str(EXTRACT), "--out", str(out), "--frames", str(frames), "--size", size,
           "--seed", str(seed), "--world-seed", str(world), "--gps-noise", "5", "--heading-noise", "4",
           "--errors", SCHEDULE, *WORLD)  # fmt: skip


def study(drive: Path, map_path: Path, out: Path, *extra: str) -> None:
    mapval("study", "--dataset", str(drive), "--split", "val", "--map", str(map_path), "--predictions",
           str(drive / "predictions"), "--out", str(out), "--workers", "1", "--examples", "0", *extra)  # fmt: skip


def true_poses(drive: Path, out: Path) -> Path:
    """A poses.csv of the drive's true poses (from its synth truth)."""
    with out.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("frame", "lat", "lon", "heading_deg"))
        for name, t in sorted(read_truth(drive).items()):
            writer.writerow((name, t["true_lat"], t["true_lon"], t["true_heading_deg"]))
    return out


def frames_csv(report: Path) -> dict[str, dict[str, str]]:
    with (report / "frames.csv").open(newline="") as f:
        return {r["frame"]: r for r in csv.DictReader(f) if r["dropped"] == "no"}


def column(rows: dict[str, dict[str, str]], name: str) -> np.ndarray:
    return np.array([float(r[name]) if r[name] else math.nan for r in rows.values()])


def judged(rows: dict[str, dict[str, str]], name: str) -> np.ndarray:
    """A metric's column, NaN (never below a threshold) for the frames not judged (no map road near them): the
    node reports none of them, so an error in one is not typed and a clean one is not reported."""
    return np.where([not r.get("not_judged") for r in rows.values()], column(rows, name), math.nan)


def records(paths: list[Path]) -> dict[str, np.ndarray]:
    """The ground truth's metrics of the judged frames in ``frames.jsonl`` files (a study's, or its folds')."""
    rows = [json.loads(line) for p in paths for line in p.read_text().splitlines()[1:]]
    rows = [r for r in rows if r["dropped"] == "no" and not r.get("not_judged")]  # the frames the study fits on
    return {m: np.array([math.nan if r[f"{m}_gt"] is None else r[f"{m}_gt"] for r in rows]) for m in ALARM_METRICS}


def fit_before(clean: dict[str, np.ndarray], rate: float) -> ThresholdSet:
    """The rule this bench replaced: the largest common per-metric count with at most ⌊rate·n⌋ frames alarmed."""
    allowed = math.floor(rate * len(clean["dice"]) + 1e-9)
    for j in range(allowed, -1, -1):
        t = {m: order_threshold(clean[m], j) for m in ALARM_METRICS}
        if joint_share(clean, t)[0] <= allowed:
            break
    return ThresholdSet("error", "before", t["dice"], t["ios"], t["iom"])


def score(rows: dict[str, dict[str, str]], truth: dict, t: ThresholdSet) -> dict[str, int]:
    """The counters of one threshold set on one studied drive (the node's rule, before debouncing)."""
    pred = node_types(*(judged(rows, f"{m}_pred") for m in ("dice", "ios", "iom")), t)
    gt = node_types(*(judged(rows, f"{m}_gt") for m in ("dice", "ios", "iom")), t)
    c = dict.fromkeys(COUNTS, 0)
    for name, reported in zip(rows, pred, strict=True):
        injected = [e for e in truth[name]["errors"] if e["area_m2"] >= VISIBLE_M2]
        if injected:
            c["errors"] += 1
            c["typed"] += reported in (injected[0]["kind"], BOTH)
        elif truth[name]["scheduled_error"] == "none":
            c["clean"] += 1
            c["clean_reported"] += reported != NONE
    c["gt_frames"], c["gt_alarms"] = len(gt), int(np.count_nonzero(gt != NONE))
    return c


def interval(k: int, n: int) -> str:
    """k of n with its two-sided 90 % Clopper-Pearson interval."""
    if n == 0:
        return "0 of 0"
    low = 0.0 if k == 0 else 1.0 - upper_rate(n - k, n, 0.95)
    return f"{k} of {n} ({100 * k / n:.1f} %, {100 * low:.1f}–{100 * upper_rate(k, n, 0.95):.1f})"


def make(w: int, args: argparse.Namespace) -> None:
    """World ``w``'s two drives, the learn drive's two studies, and the apply drive judged by each."""
    root = args.out / f"world{w}"
    learn, apply = root / "learn", root / "apply"
    synth(learn, args.learn_frames, 4 * w + 1, w, args.size)
    synth(apply, args.apply_frames, 4 * w + 2, w, args.size)
    given = learn / "map.osm.pbf"
    learnt = ["--edge-tolerance", str(args.edge_tolerance), "--coverage-radius", str(args.coverage_radius)]
    applied: list[str] = []
    if args.true_poses:
        learnt += ["--poses", str(true_poses(learn, root / "learn_true_poses.csv"))]
        applied += ["--poses", str(true_poses(apply, root / "apply_true_poses.csv"))]
        if args.pose_sigma is not None:
            learnt += ["--pose-sigma", str(args.pose_sigma)]
    study(learn, given, root / "learn_given", "--no-repair", *learnt)
    study(learn, given, root / "learn_repair", *learnt)
    for name, judged_map in (("given", given), ("repair", root / "learn_repair" / "repaired.osm")):
        thresholds = root / f"learn_{name}" / "thresholds.yaml"
        study(apply, judged_map, root / f"apply_{name}", "--thresholds", str(thresholds), "--no-repair", *applied)


def oracle(rows: dict[str, dict[str, str]], truth: dict, rate: float) -> tuple[dict[str, int], tuple[float, float]]:
    """The most visible errors any IoS/IoM pair types on this drive with at most ⌊rate·n⌋ of its ground truths
    alarmed, the pair chosen on the drive itself (dice at 0: a dice alarm alone names no type): what no
    calibration can beat."""
    ios_p, iom_p, ios_g, iom_g = (judged(rows, f"{m}_{w}") for w in ("pred", "gt") for m in ("ios", "iom"))
    kinds = [[e["kind"] for e in truth[f]["errors"] if e["area_m2"] >= VISIBLE_M2][:1] for f in rows]
    fp_kind, fn_kind = (np.array([k == [kind] for k in kinds]) for kind in ("fp", "fn"))
    clean = np.array([not k and truth[f]["scheduled_error"] == "none" for f, k in zip(rows, kinds, strict=True)])

    def below(values: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return (values[None, :] < candidates[:, None]).astype(int)

    cand = [np.unique(np.r_[0.0, np.round(v[np.isfinite(v)], 3) + 0.0005]) for v in (ios_p, iom_p)]
    s_gt, m_gt = below(ios_g, cand[0]), below(iom_g, cand[1])
    s_pred, m_pred = below(ios_p, cand[0]), below(iom_p, cand[1])
    gt_alarms = s_gt.sum(1)[:, None] + m_gt.sum(1)[None, :] - s_gt @ m_gt.T
    typed = s_pred[:, fp_kind].sum(1)[:, None] + m_pred[:, fn_kind].sum(1)[None, :]
    clean_alarms = (
        s_pred[:, clean].sum(1)[:, None] + m_pred[:, clean].sum(1)[None, :] - s_pred[:, clean] @ m_pred[:, clean].T
    )
    score_ = np.where(gt_alarms <= math.floor(rate * len(rows) + 1e-9), typed * 10_000 - gt_alarms, -1)
    i, j = np.unravel_index(int(np.argmax(score_)), score_.shape)
    counts = {"typed": int(typed[i, j]), "errors": int(fp_kind.sum() + fn_kind.sum()), "clean": int(clean.sum())}
    counts |= {"clean_reported": int(clean_alarms[i, j]), "gt_alarms": int(gt_alarms[i, j]), "gt_frames": len(rows)}
    return counts, (float(cand[0][i]), float(cand[1][j]))


def judge(w: int, args: argparse.Namespace, totals: dict[str, dict[str, int]]) -> None:
    """Score world ``w``'s apply drive with every threshold set, and the oracle; add the counts to ``totals``."""
    root = args.out / f"world{w}"
    truth = read_truth(root / "apply")
    for name in ("given", "repair"):
        learnt = root / f"learn_{name}"
        rows = frames_csv(root / f"apply_{name}")
        sets = {"written": read_thresholds(learnt / "thresholds.yaml")[0][0]}
        if name == "given":
            sets["rule before"] = fit_before(records([learnt / "frames.jsonl"]), DEFAULT_RATE)
        else:  # the frames judged on maps repaired without them (repaired/<fold>/), which the study fits on
            held_out = records(sorted((learnt / "repaired").glob("*/frames.jsonl")))
            sets["rule before, held-out repair"] = fit_before(held_out, DEFAULT_RATE)
        scored = {fit: (score(rows, truth, t), f"{t.dice:.3f}/{t.ios:.3f}/{t.iom:.3f}") for fit, t in sets.items()}
        best, (ios, iom) = oracle(rows, truth, DEFAULT_RATE)
        scored["oracle on this drive"] = best, f"0/{ios:.4f}/{iom:.4f}"
        for fit, (c, t) in scored.items():
            cell = totals.setdefault(f"{name} / {fit}", dict.fromkeys(COUNTS, 0))
            for k in COUNTS:
                cell[k] += c[k]
            print(f"world {w} {name} / {fit}: dice/IoS/IoM {t}: typed {c['typed']}/{c['errors']}, clean "
                  f"{c['clean_reported']}/{c['clean']}, gt {c['gt_alarms']}/{c['gt_frames']}", flush=True)  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", default="5,6,7,8", help="world seeds, comma-separated")
    parser.add_argument("--learn-frames", type=int, default=80)
    parser.add_argument("--apply-frames", type=int, default=100)
    parser.add_argument("--size", default="256x128")
    parser.add_argument("--out", type=Path, default=Path("/tmp/calib_bench"))
    parser.add_argument(
        "--edge-tolerance",
        type=float,
        default=0.0,
        help="the learn studies' map-edge tolerance (m; applied with their files)",
    )
    parser.add_argument(
        "--coverage-radius",
        type=float,
        default=COVERAGE_RADIUS_M,
        help="the learn studies' coverage radius (m; applied with their files)",
    )
    parser.add_argument("--rescore", action="store_true", help="score the studies already in --out again")
    parser.add_argument("--true-poses", action="store_true", help="study both drives at their true poses")
    parser.add_argument("--pose-sigma", type=float, help="with --true-poses: the learn studies' --pose-sigma (m)")
    args = parser.parse_args()
    if not args.rescore:
        shutil.rmtree(args.out, ignore_errors=True)
        args.out.mkdir(parents=True)
    start = time.monotonic()
    totals: dict[str, dict[str, int]] = {}
    for w in (int(w) for w in args.worlds.split(",")):
        if not args.rescore:
            make(w, args)
        judge(w, args, totals)
    print(f"worlds {args.worlds} ({' '.join(WORLD)}), learn {args.learn_frames} frames, apply {args.apply_frames}, "
          f"GPS 5 m / 4°, {args.size}, errors {SCHEDULE}, false-alarm rate {DEFAULT_RATE}, "
          f"edge tolerance {args.edge_tolerance:g} m, coverage radius {args.coverage_radius:g} m, poses "
          f"{f'true (--pose-sigma {args.pose_sigma})' if args.true_poses else 'corrected'}")  # fmt: skip
    print("| map judged / thresholds | apply: errors typed | apply: clean reported | apply: ground truth alarmed |")
    print("|---|---|---|---|")
    for name, c in totals.items():
        print(f"| {name} | {interval(c['typed'], c['errors'])} | {interval(c['clean_reported'], c['clean'])} | "
              f"{interval(c['gt_alarms'], c['gt_frames'])} |")  # fmt: skip
    print(f"{time.monotonic() - start:.0f} s wall, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
