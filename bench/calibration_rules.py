"""Ways of counting the learn frames a threshold lets below, scored on a second drive (issue 21: does counting per
street help?), from the studies `bench/calibration_bench.py` left in --out.

The error set is fit on each learn study's ground truth (as given: its frames.jsonl; with repair: the frames
judged on maps repaired without them) at several confidences, the frames let below counted three ways:

- ``frames`` (the study's rule, :func:`~mapval_ros.study.calibration.calibrate`): each frame below a threshold
  is one of the ``a`` of ``n`` frames allowed;
- ``street-weighted``: a frame below counts its whole street, every learn frame of the way with most error in
  its record (a frame with no road error is its own street): ``a`` of ``n`` frames, as if each street were
  drawn as often as the learn drive met it and all its frames alarmed;
- ``streets``: the unit is the street: a street alarms when any of its frames is below, ``a`` of ``k`` streets.

Each is scored on the apply drive as `calibration_bench.py` scores the written set (typed errors, clean frames
reported, ground truth alarmed). With ``--true-poses`` the apply drives are studied again at their true poses
(the synth truth, as a node at the vehicle's true pose without correction judges them) and scored there too.

``--node-drive DIR`` instead makes the two drives of test/study/test_study_node_drive.py (learn: 20 frames, seed 5,
studied as given at the study's default map-edge tolerance, as the test; apply: the test's 23 frames in stretches,
seed 16, no GPS noise, at the learn study's tolerance from its file), fits the error and warn sets on
the learn frames by each rule, and feeds the apply drive's predictions, judged at the corrected and at the true
poses, through the node's debouncing (:class:`~mapval_ros.runtime.alarms.AlarmTracker`): the level at the end
of the second clean stretch, which the test asserts is OK.

    python bench/calibration_rules.py [--out DIR] [--worlds 5,6,7,8] [--true-poses]
    python bench/calibration_rules.py --node-drive DIR
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from calibration_bench import (
    COUNTS,
    EXTRACT,
    SCHEDULE,
    column,
    frames_csv,
    interval,
    judged,
    mapval,
    score,
    study,
    true_poses,
)

from mapval_ros.runtime.alarms import AlarmTracker, Level, default_alarms
from mapval_ros.study import calibration as cal
from mapval_ros.study.thresholds import ThresholdSet
from mapval_ros.synth.truth import read_truth

RULES = ("frames", "street-weighted", "streets")
CONFIDENCES = (0.9, 0.75, 0.5, 0.3)
#: The node test's world (test/_study.py MAP_ERROR) and its second drive's stretches (kind, frames).
NODE_WORLD = ["--map-shift", "0.8", "--map-width", "0.75,1.3", "--unmapped-service", "0.3333333333333333"]
NODE_STRETCHES = (("none", 6), ("fp:12x4", 6), ("none", 7), ("fn:12x4", 5))  # test_study_node_drive.py


def learn_rows(learnt: Path, repaired: bool) -> list[dict]:
    paths = sorted((learnt / "repaired").glob("*/frames.jsonl")) if repaired else [learnt / "frames.jsonl"]
    rows = [json.loads(line) for p in paths for line in p.read_text().splitlines()[1:]]
    return [r for r in rows if r["dropped"] == "no" and not r.get("not_judged")]  # the frames the study fits on


def streets(rows: list[dict]) -> np.ndarray:
    """Each frame's street: the way with most FP + FN in its record; a frame without one is its own."""
    out = []
    for i, r in enumerate(rows):
        roads = [e for e in r["roads"] if e["way_id"] is not None]
        out.append(str(max(roads, key=lambda e: e["fp_m2"] + e["fn_m2"])["way_id"]) if roads else f"frame {i}")
    return np.array(out, dtype=object)


def fit(
    metrics: cal.Metrics, street: np.ndarray, rule: str, confidence: float, rate: float = cal.DEFAULT_RATE
) -> ThresholdSet:
    """The greedy split of :func:`~mapval_ros.study.calibration.calibrate` with the frames below counted by
    ``rule`` (``frames`` is the study's rule itself)."""
    if rule == "frames":
        t = cal.calibrate(metrics, rate, confidence).thresholds
        return ThresholdSet("error", rule, t["dice"], t["ios"], t["iom"])
    names, index = np.unique(street, return_inverse=True)
    size = np.bincount(index)
    units = len(names) if rule == "streets" else len(street)
    allowed = max(cal.allowed_alarms(units, rate, confidence), 0)

    def cost(t: cal.Thresholds) -> int:
        below = np.zeros(len(street), dtype=bool)
        for m in cal.ALARM_METRICS:
            with np.errstate(invalid="ignore"):
                below |= metrics[m] < t[m]
        hit = np.bincount(index, weights=below, minlength=len(names)) > 0
        return int(hit.sum() if rule == "streets" else size[hit].sum())

    t = {m: cal.order_threshold(metrics[m], 0) for m in cal.ALARM_METRICS}
    while True:
        steps = []
        for m in cal.ALARM_METRICS:
            values = metrics[m]
            k = int(np.count_nonzero(values < t[m]))
            higher = math.nan
            while k < np.count_nonzero(np.isfinite(values)) and not higher > t[m]:
                k += 1
                higher = cal.order_threshold(values, k)
            if higher > t[m] and cost({**t, m: higher}) <= allowed:
                steps.append((higher - t[m], m, higher))
        if not steps:
            return ThresholdSet("error", rule, t["dice"], t["ios"], t["iom"])
        _, m, t[m] = max(steps)


def at_true_poses(root: Path, name: str) -> Path:
    """World ``root``'s apply drive studied at its true poses with the ``name`` learn study's thresholds (made
    once), on the map that study judges with (and its map-edge tolerance, which apply mode takes from the file)."""
    out = root / f"apply_{name}_true_poses"
    if not (out / "frames.csv").is_file():
        judged_map = root / "learn" / "map.osm.pbf" if name == "given" else root / "learn_repair" / "repaired.osm"
        poses = true_poses(root / "apply", root / "apply_true_poses.csv")
        thresholds = str(root / f"learn_{name}" / "thresholds.yaml")
        study(root / "apply", judged_map, out, "--thresholds", thresholds, "--no-repair", "--poses", str(poses))
    return out


def gt_metrics(rows: list[dict]) -> cal.Metrics:
    return {m: np.array([math.nan if r[f"{m}_gt"] is None else r[f"{m}_gt"] for r in rows]) for m in cal.ALARM_METRICS}


def node_drive(root: Path) -> None:
    """The node test's two drives, and the node's level at the end of its second clean stretch by rule."""
    learn, apply = root / "learn", root / "apply"
    if not (root / "learn_study" / "frames.jsonl").is_file():
        common = ["--map", str(EXTRACT), "--size", "256x128", *NODE_WORLD]
        mapval("synth", "--out", str(learn), "--frames", "20", "--seed", "5", "--gps-noise", "5",
               "--heading-noise", "4", "--errors", SCHEDULE, *common)  # fmt: skip
        schedule = ",".join(f"{kind}*{count}" for kind, count in NODE_STRETCHES)
        mapval("synth", "--out", str(apply), "--frames", "24", "--seed", "16", "--world-seed", "5",
               "--errors", schedule, *common)  # fmt: skip
        study(learn, learn / "map.osm.pbf", root / "learn_study", "--no-repair")
        thresholds = ("--thresholds", str(root / "learn_study" / "thresholds.yaml"), "--no-repair")
        study(apply, apply / "map.osm.pbf", root / "apply_corrected", *thresholds)
        poses = true_poses(apply, root / "apply_true_poses.csv")
        study(apply, apply / "map.osm.pbf", root / "apply_true_poses", *thresholds, "--poses", str(poses))
    rows = learn_rows(root / "learn_study", repaired=False)
    metrics, street = gt_metrics(rows), streets(rows)
    end = sum(count for _, count in NODE_STRETCHES[:3]) - 1
    print(
        f"learn: {len(rows)} frames on {len(set(street))} streets; lowest IoS", np.round(np.sort(metrics["ios"])[:3], 3)
    )
    first = sum(count for _, count in NODE_STRETCHES[:2])
    for pose, label in (("apply_corrected", "corrected poses"), ("apply_true_poses", "true poses")):
        ios = column(frames_csv(root / pose), "ios_gt")[first : end + 1]
        print(f"second clean stretch, ground truth IoS at the {label}:", np.round(ios, 3))
    print("The level at the end of the second clean stretch (the test asserts OK):")
    print("| frames let below counted by | confidence | warn dice / IoS / IoM | corrected poses | true poses |")
    print("|---|---|---|---|---|")
    for rule in RULES:
        for confidence in CONFIDENCES:
            error = fit(metrics, street, rule, confidence)
            warn_rate = min(cal.WARN_FACTOR * cal.DEFAULT_RATE, 0.5)
            warn = fit(metrics, street, rule, confidence, warn_rate)
            pair = {m: (max(getattr(warn, m), getattr(error, m)), getattr(error, m)) for m in cal.ALARM_METRICS}
            levels = []
            for pose in ("apply_corrected", "apply_true_poses"):
                apply_rows = frames_csv(root / pose)
                tracker = AlarmTracker(default_alarms(**pair))
                values = {m: judged(apply_rows, f"{m}_pred") for m in cal.ALARM_METRICS}  # NaN: as the node
                for i in range(end + 1):
                    level = tracker.update({m: float(values[m][i]) for m in cal.ALARM_METRICS}).level
                levels.append(Level(level).name)
            shown = " / ".join(f"{pair[m][0]:.3f}" for m in ("dice", "ios", "iom"))
            print(f"| {rule} | {confidence:g} | {shown} | {levels[0]} | {levels[1]} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", default="5,6,7,8", help="world seeds, comma-separated")
    parser.add_argument("--out", type=Path, default=Path("/tmp/calib_bench"), help="calibration_bench.py's --out")
    parser.add_argument("--true-poses", action="store_true", help="also study the apply drives at their true poses")
    parser.add_argument("--node-drive", type=Path, help="the node test's drives in this folder instead (made once)")
    args = parser.parse_args()
    if args.node_drive is not None:
        node_drive(args.node_drive)
        return 0
    totals: dict[tuple[str, str, float], dict[str, int]] = {}
    for w in (int(w) for w in args.worlds.split(",")):
        root = args.out / f"world{w}"
        truth = read_truth(root / "apply")
        for name in ("given", "repair"):
            rows = learn_rows(root / f"learn_{name}", name == "repair")
            judged = {"corrected": frames_csv(root / f"apply_{name}")}
            if args.true_poses:
                judged["true poses"] = frames_csv(at_true_poses(root, name))
            for rule in RULES:
                for confidence in CONFIDENCES:
                    t = fit(gt_metrics(rows), streets(rows), rule, confidence)
                    for pose, apply_rows in judged.items():
                        c = score(apply_rows, truth, t)
                        cell = totals.setdefault((f"{name}, {pose}", rule, confidence), dict.fromkeys(COUNTS, 0))
                        for k in COUNTS:
                            cell[k] += c[k]
    print(f"worlds {args.worlds}, false-alarm rate {cal.DEFAULT_RATE}, error set fit on the learn drive")
    print("| map, apply poses | counted by | confidence | errors typed | clean reported | ground truth alarmed |")
    print("|---|---|---|---|---|---|")
    for (where, rule, confidence), c in totals.items():
        cells = (interval(c["typed"], c["errors"]), interval(c["clean_reported"], c["clean"]))
        print(
            f"| {where} | {rule} | {confidence:g} | {' | '.join(cells)} | {interval(c['gt_alarms'], c['gt_frames'])} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
