"""The study's outputs in REPORT_DIR: ``frames.csv``, ``summary.json``, ``thresholds.yaml`` and ``report.md``.

Each is written whole or not at all (:class:`AtomicOutput`). ``summary.json``
holds every number ``report.md`` shows; ``report.md`` shows the figures inline.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..dataset.atomic_output import AtomicOutput
from ..localize.poses import format_number
from .analysis import TRUE_ERROR_M2, Analysis, Curves
from .classify import BOTH, DICE, FN, FP
from .plots import FIGURES
from .record import COLUMNS, INTEGER, TEXT
from .roads import roads_markdown, roads_summary
from .threshold_report import false_alarm_markdown, false_alarms, num, pct
from .thresholds import METRICS

#: The record's columns, then the study's own: whether the frame was kept, how each threshold set reports it.
CSV_COLUMNS = COLUMNS + ("kept", "reported", "reported_warn", "note")
_TEXT = TEXT | {"reported", "reported_warn"}
_INTEGER = INTEGER | {"kept"}
_DIGITS = {"lat": 8, "lon": 8, "heading_deg": 4, "shift_m": 3, "fp_area_m2": 3, "fn_area_m2": 3, "cell_area_m2": 4}


def _cell(name: str, value: str | float | None) -> str:
    if value is None or name in _TEXT:
        return "" if value is None else str(value)
    value = float(value)
    if not math.isfinite(value):
        return "" if name in _INTEGER else "nan"
    if name in _INTEGER:
        return str(int(value))
    return format_number(value, _DIGITS.get(name, 6))


def write_frames_csv(analysis: Analysis, path: Path) -> None:
    """One row a frame, sorted by name, with whether it was kept and how each threshold set reports it."""
    error, warn = analysis.reported(analysis.error), analysis.reported(analysis.warn)
    with AtomicOutput(path) as out:
        writer = csv.writer(out.file)
        writer.writerow(CSV_COLUMNS)
        for i, record in enumerate(analysis.records):
            studied = bool(analysis.studied[i])
            row = {
                **vars(record),
                "kept": int(analysis.kept[i]) if studied else None,
                "reported": error[i] if studied else "",
                "reported_warn": warn[i] if studied else "",
            }
            writer.writerow([_cell(c, row.get(c)) for c in CSV_COLUMNS])
        out.commit()


def _json_safe(value: Any) -> Any:  # JSON-shaped data, nested: its leaves of any value type
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def summary(analysis: Analysis, curves: Curves, inputs: dict) -> dict:
    """Every number of the report, as JSON values (NaN as null)."""
    before, after = analysis.dice_change()
    everything = analysis.studied
    return _json_safe(
        {
            "inputs": inputs,
            "frames": {
                "total": len(analysis.records),
                "studied": int(everything.sum()),
                "dropped_ground": len(analysis.dropped_ground),
                "unusable": len(analysis.unusable),
                "not_judged": len(analysis.not_judged),
                "kept": int(analysis.kept.sum()),
                "kept_above_dice": analysis.cut,
                "corrected": int(np.nansum(analysis.values["corrected"][everything])),
            },
            "dropped_ground": analysis.dropped_ground,
            "unusable": [{"frame": f, "reason": r} for f, r in analysis.unusable],
            "not_judged": [{"frame": f, "reason": r} for f, r in analysis.not_judged],
            "dice_before": before.to_dict(),
            "dice_after": after.to_dict(),
            "boxes": {who: {m: b.to_dict() for m, b in boxes.items()} for who, boxes in analysis.boxes.items()},
            "thresholds": {s.name: s.to_dict() for s in (analysis.error, analysis.warn)},
            "threshold_sets": {r: {s.name: s.to_dict() for s in pair} for r, pair in analysis.sets.items()},
            "false_alarms": false_alarms(analysis),
            "true_error_m2": TRUE_ERROR_M2,
            "rates": {
                s.name: {
                    "kept": analysis.rates(s, analysis.kept).to_dict(),
                    "studied": analysis.rates(s, everything).to_dict(),
                }
                for s in (analysis.error, analysis.warn)
            },
            "rates_by_recipe": {
                r: {s.name: analysis.rates(s, everything).to_dict() for s in pair} for r, pair in analysis.sets.items()
            },
            "pixels": {s.name: analysis.pixel_scores(s) for s in (analysis.error, analysis.warn)},
            "roads": roads_summary(analysis.studied_records),
            "curves": {
                "thresholds": curves.thresholds,
                "relative_count": curves.relative_count,
                "precision": curves.precision,
                "recall": curves.recall,
            },
        }
    )


def write_summary(data: dict, path: Path) -> None:
    with AtomicOutput(path) as out:
        json.dump(data, out.file, indent=1, allow_nan=False)
        out.file.write("\n")
        out.commit()


def _rates_table(rows: list[tuple[str, dict, dict]]) -> list[str]:
    """One row per (label, thresholds, rates) of :meth:`Analysis.rates`."""
    lines = [
        "| set | thresholds (dice / IoS / IoM) | reported | fp | fn | fp+fn | dice alone | predictions with a true "
        "error reported | predictions agreeing with the truth reported |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, t, r in rows:
        lines.append(
            f"| {label} | {num(t['dice'])} / {num(t['ios'])} / {num(t['iom'])} | "
            f"{r['reported']} of {r['frames']} ({pct(r['reported_share'])}) | "
            f"{r['by_type'][FP]} | {r['by_type'][FN]} | {r['by_type'][BOTH]} | {r['by_type'][DICE]} | "
            f"{r['with_true_error_reported']} of {r['with_true_error']} ({pct(r['detection_rate'])}) | "
            f"{r['agreeing_reported']} of {r['agreeing']} ({pct(r['false_alarm_rate'])}) |"
        )
    return lines


def report_markdown(data: dict, examples: list[tuple[str, str, str]]) -> str:
    """``report.md``: every table of the study, the figures inline; ``examples`` are (file, frame, type)."""
    lines = _frames_markdown(data) + _roi_markdown(data) + _correction_markdown(data) + _metrics_markdown(data)
    lines += false_alarm_markdown(data)
    lines += _reported_markdown(data) + _pixels_markdown(data) + roads_markdown(data["roads"])
    lines += _examples_markdown(examples) + _files_markdown()
    return "\n".join(lines) + "\n"


def _frames_markdown(data: dict) -> list[str]:
    """The inputs and what became of the frames: the reader first learns what was studied and what was not."""
    f, inputs = data["frames"], data["inputs"]
    lines = [
        "# Street-map validation study",
        "",
        f"Dataset `{inputs['dataset']}`, split {inputs['split']}, "
        f"map(s) {', '.join(f'`{m}`' for m in inputs['maps'])}, predictions "
        f"`{inputs['predictions']}`, poses from {inputs['poses']}.",
        "",
        "## Frames",
        "",
        "| frames | dropped (label ground) | unusable | studied | not judged (no map road near) "
        "| localization corrected | kept for the thresholds |",
        "|---|---|---|---|---|---|---|",
        f"| {f['total']} | {f['dropped_ground']} | {f['unusable']} | {f['studied']} | {f['not_judged']} | "
        f"{f['corrected']} | {f['kept']} (ground-truth dice > {num(f['kept_above_dice'])}) |",
        "",
    ]
    if data["dropped_ground"]:
        lines += [
            "<details><summary>Frames dropped because their ground truth holds the label ground</summary>",
            "",
            ", ".join(data["dropped_ground"]),
            "",
            "</details>",
            "",
        ]
    if data["unusable"]:
        lines += ["Frames that could not be studied:", ""]
        lines += [f"- {u['frame']}: {u['reason']}" for u in data["unusable"]] + [""]
    if data["not_judged"]:
        lines += [
            "Frames measured but not judged (as the node judges them: no report, not in the thresholds' fit; the map "
            "repair learns from them):",
            "",
        ]
        lines += [f"- {u['frame']}: {u['reason']}" for u in data["not_judged"]] + [""]
    return lines


def _roi_markdown(data: dict) -> list[str]:
    """The learnt region of interest, when there is one: every number below was measured inside it."""
    if not data["inputs"].get("roi_learned"):
        return []
    return [
        "## Region of interest",
        "",
        "Learnt from the ground truth: pixels that never show ground (ego vehicle, borders) in most frames "
        "are outside (black); every frame was measured with it, and `thresholds.yaml` names it.",
        "",
        f"![region of interest]({data['inputs']['roi_learned']})",
        "",
    ]


def _correction_markdown(data: dict) -> list[str]:
    """Dice before and after the localization correction: how much of the map's disagreement was the pose."""
    b, a = data["dice_before"], data["dice_after"]
    return [
        "## Localization correction",
        "",
        f"Ground-truth dice against the map, studied frames: **{num(b['mean'], 2)} ± {num(b['std'], 2)} "
        f"before, {num(a['mean'], 2)} ± {num(a['std'], 2)} after** the correction "
        f"(median {num(b['median'])} → {num(a['median'])}).",
        "",
        "![dice before and after the correction](dice_correction.png)",
        "",
    ]


def _metrics_markdown(data: dict) -> list[str]:
    """The metrics' spread for ground truth and prediction, which the thresholds are read from."""
    lines = [
        "## Validation metrics and thresholds",
        "",
        "| metric | who | n | mean ± std | lower whisker | lower quartile | median | upper quartile |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for metric in METRICS:
        for who, name in (("gt", "ground truth"), ("pred", "prediction")):
            s = data["boxes"][who][metric]
            lines.append(
                f"| {metric} | {name} | {s['n']} | {num(s['mean'])} ± {num(s['std'])} | "
                f"{num(s['lower_whisker'])} | {num(s['q1'])} | {num(s['median'])} | {num(s['q3'])} |"
            )
    return lines + ["", "![box plots of the metrics](metric_boxes.png)", ""]


def _reported_markdown(data: dict) -> list[str]:
    """Which frames each threshold set reports, and how many of them carry a true error: the sets' worth."""
    lines = [
        "## Reported frames",
        "",
        "A frame is reported by the node's rule, as the node would flag it before debouncing: `fp` when IoS is "
        "below its threshold, `fn` when IoM is, `fp+fn` when both are, `dice` when dice alone is. A prediction "
        f"*has a true error* when it differs from its ground truth on at least {data['true_error_m2']:g} m² of "
        "BEV ground; reporting one that agrees with the truth is a false alarm caused by the map.",
        "",
        "Kept frames, the written sets:",
        "",
    ]
    written = [(f"{n} ({data['thresholds'][n]['source']})", data["thresholds"][n]) for n in ("error", "warn")]
    lines += _rates_table([(label, t, data["rates"][t["name"]]["kept"]) for label, t in written])
    lines += ["", "All studied frames the node judges (it meets these on a drive), every set:", ""]
    lines += _rates_table(
        [
            (f"{recipe} {name}", pair[name], data["rates_by_recipe"][recipe][name])
            for recipe, pair in data["threshold_sets"].items()
            for name in ("error", "warn")
        ]
    )
    return lines + ["", "![relative count of reported frames](relative_count.png)", ""]


def _pixels_markdown(data: dict) -> list[str]:
    """Whether the cells a report points at are the wrong ones: what a user looking at the overlay is shown."""
    lines = [
        "## Identified against true error cells",
        "",
        "Pixel (BEV cell) precision = identified ∩ true / identified, recall = identified ∩ true / true, over "
        "the kept frames a set reports; identified = prediction against the map, true = prediction against "
        "the ground truth.",
        "",
        "| set | type | frames | precision | recall |",
        "|---|---|---|---|---|",
    ]
    for name in ("error", "warn"):
        for kind in ("all", FP, FN):
            p = data["pixels"][name][kind]
            lines.append(f"| {name} | {kind} | {p['frames']} | {pct(p['precision'])} | {pct(p['recall'])} |")
    return lines + ["", "![pixel precision and recall](precision_recall.png)", ""]


def _examples_markdown(examples: list[tuple[str, str, str]]) -> list[str]:
    """The worst reported frames as pictures (file, frame, type), when the study drew any."""
    if not examples:
        return []
    lines = [
        "## Examples: the worst reported frames",
        "",
        "Camera view with the prediction and the map's error regions; BEV overlay; identified against true "
        "error cells.",
        "",
    ]
    for file, frame, kind in examples:
        lines += [f"### {frame} ({kind})", "", f"![{frame}]({file})", ""]
    return lines


def _files_markdown() -> list[str]:
    """What each file in REPORT_DIR holds, so a reader of report.md finds the numbers behind it."""
    lines = [
        "## Files",
        "",
        "- `frames.csv`: one row a frame; `roads.csv`: one row per frame and road with errors; "
        "`summary.json`: every number above; "
        "`thresholds.yaml`: the node's parameters; `frames.jsonl`: the per-frame records (for `--resume`).",
    ]
    return lines + [f"- `{name}`: {what}" for name, what in FIGURES.items()]


def write_report(text: str, path: Path) -> None:
    with AtomicOutput(path) as out:
        out.file.write(text)
        out.commit()
