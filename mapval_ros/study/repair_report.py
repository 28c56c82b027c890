"""The map repair in ``summary.json`` and ``report.md``: what changed, and the ground truth's fit before and after."""

from __future__ import annotations

import math

import numpy as np

from .record import FrameRecord
from .repair import CHANGES_CSV, CHANGES_GEOJSON, FIGURE, REPAIRED_MAP, Repair, change_row
from .repair_added import EXPLAINED_M

#: The report lists this many changes (all are in ``map_changes.csv``).
SHOWN = 20


def _dice(records: list[FrameRecord]) -> dict[str, float]:
    values = np.array([r.number("dice_gt") for r in records if r.studied], dtype=np.float64)
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return {"mean": math.nan, "median": math.nan}
    return {"mean": float(values.mean()), "median": float(np.median(values))}


def repair_summary(repair: Repair, given: list[FrameRecord], repaired: list[FrameRecord]) -> dict[str, object]:
    """``summary.json``'s ``repair``: the counts, the ground truth's dice after correction on each map, the changes."""
    return {
        **repair.summary(),
        "dice_gt_given_map": _dice(given),
        "dice_gt_repaired_map": _dice(repaired),
        "changes": [change_row(c) for c in repair.changes],
    }


def _num(value: object, digits: int) -> str:
    return f"{value:.{digits}f}" if isinstance(value, float) and math.isfinite(value) else ""


def repair_markdown(data: dict) -> str:
    """The report's section on the repair (appended after the study's own)."""
    g, r = data["dice_gt_given_map"], data["dice_gt_repaired_map"]
    sigma = data["gps_sigma_m"]
    anchor = (
        f"the poses' σ as given {sigma:.2g} m" if data["gps_sigma_given"] else f"the GPS's σ from the fit {sigma:.1f} m"
    )
    lines = [
        "",
        "## Map repair",
        "",
        f"Learnt from {data['frames']} frames: {data['ways_fitted']} ways seen well enough to fit (both edges in "
        f"a frame), **{data['ways_changed']} changed, {data['ways_added']} added** (roads the map lacks, from the "
        f"{data['frames_placed']} frames the fit placed to {EXPLAINED_M:g} m); {anchor}. "
        f"Ground-truth dice after the correction: {_num(g['mean'], 3)} (median "
        f"{_num(g['median'], 3)}) on the given map, **{_num(r['mean'], 3)}** (median {_num(r['median'], 3)}) on "
        f"the repaired map, each of {data['folds']} folds of the frames on the map repaired from the others (as a "
        f"later drive meets `{REPAIRED_MAP}`): every figure above is of that pass. All changes: `{CHANGES_CSV}`, "
        f"`{CHANGES_GEOJSON}`.",
        "",
        f"![the map before and after the repair]({FIGURE})",
        "",
    ]
    changes = data["changes"]
    if changes:
        lines += [
            "| way | name | change | width before → after (m) | offset (m, left +) | frames | residual (m) |",
            "|---|---|---|---|---|---|---|",
        ]
        for c in changes[:SHOWN]:
            lines.append(
                f"| {c['way_id']} | {c['name']} | {c['change']} | {_num(c['width_before_m'], 2)} → "
                f"{_num(c['width_after_m'], 2)} | {_num(c['offset_m'], 2)} | {c['frames']} | "
                f"{_num(c['residual_m'], 3)} |"
            )
        if len(changes) > SHOWN:
            lines.append(f"\n{len(changes) - SHOWN} more in `{CHANGES_CSV}`.")
    return "\n".join(lines) + "\n"
