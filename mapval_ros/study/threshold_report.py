"""The thresholds the study writes and what they cost: ``thresholds.yaml`` and the report's false-alarm section.

For each threshold set (the one written, and the others for comparison): the
frames of the clean ground truth its error set alarms on (a perfect segmentation
at the corrected pose: every alarm there is the map's), and for the derived sets
the same counted on sequences held out of the fit (:mod:`.calibration`).
"""

from __future__ import annotations

import math
from pathlib import Path

from ..dataset.atomic_output import AtomicOutput
from .analysis import Analysis
from .calibration import CONFIDENCE, frames_for
from .config import StudyConfig
from .held_down import held_down_text
from .threshold_sets import FILE, PAPER, RATE
from .thresholds import Calibrated, thresholds_yaml


def pct(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100.0 * x:.1f} %"


def num(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def false_alarms(analysis: Analysis) -> dict:
    """Per recipe: the error set's alarms on the clean ground truth of the judged frames (what the node would
    raise on a perfect segmentation) and, for the derived sets, the cross-validated rate over sequences."""
    c = analysis.calibration
    out: dict = {
        "written": analysis.choice.recipe,
        "target_rate": c.rate,
        "alarms": c.alarms,
        "frames": c.frames,
        "confidence_target": CONFIDENCE,
        "allowed_alarms": c.allowed,
        "per_metric_frames": c.per_metric,
        "confidence": c.confidence,
        "upper_rate": c.upper_rate,
        "ground_truth": {},
        "cross_validation": {r: cv.to_dict() for r, cv in analysis.cross_validation.items()},
        "held_down": [h.to_dict() for h in analysis.held_down],
    }
    for recipe, (alarms, frames) in analysis.clean_alarms.items():
        out["ground_truth"][recipe] = {"alarms": alarms, "frames": frames, "rate": alarms / frames if frames else None}
    return out


def guarantee(f: dict, held_out: bool) -> str:
    """What the false-alarm-rate error set promises a new drive, in one sentence; ``held_out`` when the frames were
    judged on maps repaired without them (:data:`~.repair.FOLDS`)."""
    rate, conf = pct(f["target_rate"]), pct(f["confidence_target"])
    where = ", each on a map repaired from the other folds' frames" if held_out else ""
    head = f"{f['frames']} judged frames of the clean ground truth{where}"
    if f["allowed_alarms"] < 0:
        needed = frames_for(0, f["target_rate"], f["confidence_target"])
        held = (
            f"too few for {rate} of new frames with {conf} confidence ({needed} needed): none alarms, which "
            f"holds {rate} with {pct(f['confidence'])}"
        )
    else:
        held = (
            f"at most {f['allowed_alarms']} may alarm for {rate} of new frames with {conf} confidence; IoS, IoM and "
            f"dice let {'/'.join(str(j) for j in f['per_metric_frames'].values())} of their lowest below, "
            f"{f['alarms']} alarm"
        )
    return f"{head}: {held}; new frames see at most {pct(f['upper_rate'])} ({conf} upper bound)"


def written_held_down(f: dict) -> list[dict]:
    """The written thresholds held down by outliers (:mod:`.held_down`): the false-alarm-rate set's, when written."""
    return f["held_down"] if f["written"] == RATE else []


def warnings(f: dict) -> list[str]:
    """One line a written threshold held down, for ``thresholds.yaml``'s header and ``report.md``."""
    return held_down_text(written_held_down(f), f["frames"], f["target_rate"], f["confidence_target"])


def write_thresholds(analysis: Analysis, data: dict, config: StudyConfig, path: Path) -> None:
    """``thresholds.yaml``: the set the study chose (``analysis.error``/``warn``), its header saying where it comes
    from and the false-alarm rates of the clean ground truth it gives, next to the paper's set."""
    f = data["false_alarms"]
    recipe = analysis.choice.recipe
    if recipe == FILE:
        made = f"applied from {analysis.choice.applied_from} (not fit on these frames)"
    elif recipe == RATE:
        made = f"error = {guarantee(f, 'repair' in data)}; warn = the same at twice the rate"
    else:
        made = (
            f"the paper's recipe on {int(analysis.kept.sum())} kept frames (ground-truth dice > {analysis.cut:.3f}): "
            "warn = lower quartile, error = lower whisker"
        )
    lines = [f"Alarm thresholds of the validator node from `mapval study` on {data['inputs']['dataset']}:", made + "."]
    lines += warnings(f)
    lines.append("Frames of a perfect segmentation (the ground truth) the error set alarms on, before debouncing:")
    for name in (recipe, *(r for r in (RATE, PAPER) if r != recipe)):
        g = f["ground_truth"][name]
        cv = f["cross_validation"].get(name)
        held = "" if cv is None else f"; cross-validated over {cv['folds']} folds of sequences: {pct(cv['rate'])}"
        mark = " (this file)" if name == recipe else ""
        lines.append(f"  {name}{mark}: {g['alarms']} of {g['frames']} ({pct(g['rate'])}){held}")
    lines += [
        "They hold for the BEV grid, occluder set, map-edge tolerance, coverage radius and ROI below and an "
        "accurately localized vehicle.",
        "Load with: --ros-args --params-file thresholds.yaml",
    ]
    # The study's own roi.png by its name, so the folder can move (the node reads it beside the file).
    roi = config.roi
    mask = None if roi is None else roi.name if roi.resolve().parent == path.resolve().parent else str(roi.resolve())
    sets = analysis.error, analysis.warn
    with AtomicOutput(path) as out:
        out.file.write(
            thresholds_yaml(
                *sets,
                Calibrated(config.grid, config.occluders, config.edge_tolerance, config.coverage_radius, mask),
                "\n".join(lines),
            )
        )
        out.commit()


def false_alarm_markdown(data: dict) -> list[str]:
    """The report's section on the threshold sets and the false alarms of each on the clean ground truth."""
    f = data["false_alarms"]
    held_out = "repair" in data and f["written"] != FILE
    lines = [
        "## Thresholds and false alarms",
        "",
        f"`thresholds.yaml` holds the **{f['written']}** set. The false-alarm-rate set is fit so that a perfect "
        f"segmentation (the clean ground truth at the corrected pose) alarms on at most {pct(f['target_rate'])} of "
        f"new frames with {pct(f['confidence_target'])} confidence, a conservative order statistic: "
        f"{guarantee(f, held_out)}. The warn set is the same at twice the rate. The paper's set is "
        "the lower whisker (error) and quartile (warn) of the kept frames. *Alarms on the ground truth* counts the "
        "frames a perfect segmentation is alarmed on (the node's rule, before debouncing); *held out* the same on "
        "sequences left out of the fit, pooled over the folds: what a new drive over these roads can expect.",
        "",
        "| set | error thresholds dice / IoS / IoM | warn thresholds dice / IoS / IoM | alarms on the ground truth "
        "| held out |",
        "|---|---|---|---|---|",
    ]
    for recipe, pair in data["threshold_sets"].items():
        e, w = pair["error"], pair["warn"]
        g = f["ground_truth"][recipe]
        cv = f["cross_validation"].get(recipe)
        held = "n/a (applied as given)" if cv is None else f"{cv['alarms']} of {cv['frames']} ({pct(cv['rate'])})"
        mark = " (written)" if recipe == f["written"] else ""
        lines.append(
            f"| {recipe}{mark} | {num(e['dice'])} / {num(e['ios'])} / {num(e['iom'])} | "
            f"{num(w['dice'])} / {num(w['ios'])} / {num(w['iom'])} | {g['alarms']} of {g['frames']} "
            f"({pct(g['rate'])}) | {held} |"
        )
    return lines + [""] + [line for w in warnings(f) for line in (f"> **{w}**", "")]
