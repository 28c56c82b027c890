"""The study's figures (paper Figs. 8–11) as PNG, drawn with matplotlib's Agg backend (no display needed).

Each figure is written whole or not at all (:class:`AtomicOutput`). The box plots
are drawn from the study's own :class:`~.thresholds.BoxStats` (``Axes.bxp``), so
the whiskers in the figure are the thresholds in ``thresholds.yaml``.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..dataset.atomic_output import AtomicOutput
from .analysis import Analysis, Curves
from .classify import BOTH, FN, FP
from .thresholds import BoxStats

DPI = 110
_LABEL = {"dice": "dice", "ios": "IoS", "iom": "IoM"}
_TYPE_COLOUR = {"all": "black", FP: "tab:orange", FN: "tab:purple", BOTH: "tab:gray"}


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically and close it."""
    with AtomicOutput(path) as out:
        assert isinstance(out.file, io.TextIOWrapper)  # open from __enter__ on
        fig.savefig(out.file.buffer, format="png", dpi=DPI)
        out.commit()
    plt.close(fig)
    return path


def _mark_thresholds(ax: Axes, analysis: Analysis) -> None:
    for s, style in ((analysis.error, "--"), (analysis.warn, ":")):
        ax.axvline(s.dice, color="tab:red", linestyle=style, linewidth=1.2, label=f"{s.source} {s.dice:.3f}")


def dice_correction(analysis: Analysis, path: Path) -> Path:
    """Fig. 8: histograms of the ground truth's dice before and after the localization correction."""
    before, after = (analysis.values[k][analysis.studied] for k in ("dice_before", "dice_gt"))
    sb, sa = analysis.dice_change()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    bins = np.linspace(0.0, 1.0, 41)
    ax.hist(before[np.isfinite(before)], bins=bins.tolist(), alpha=0.6, label=f"before: {sb.mean:.2f} ± {sb.std:.2f}")
    ax.hist(after[np.isfinite(after)], bins=bins.tolist(), alpha=0.6, label=f"after: {sa.mean:.2f} ± {sa.std:.2f}")
    ax.axvline(analysis.cut, color="black", linewidth=1, label=f"kept above {analysis.cut:.3f}")
    ax.set_xlabel("dice, ground truth against the map")
    ax.set_ylabel("frames")
    ax.set_title("Localization correction")
    ax.legend(loc="upper left")
    fig.tight_layout()
    return save(fig, path)


def _bxp_stats(box: BoxStats, values: np.ndarray, label: str) -> dict:
    v = values[np.isfinite(values)]
    return {
        "label": label,
        "med": box.median,
        "q1": box.q1,
        "q3": box.q3,
        "whislo": box.lower_whisker,
        "whishi": box.upper_whisker,
        "fliers": v[(v < box.lower_whisker) | (v > box.upper_whisker)],
    }


def metric_boxes(analysis: Analysis, path: Path) -> Path:
    """Fig. 9: box plots of dice, IoM and IoS, ground truth and prediction, over the kept frames."""
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    stats, colours = [], []
    for metric in ("dice", "iom", "ios"):
        for who, name, colour in (("gt", "truth", "tab:blue"), ("pred", "pred.", "tab:orange")):
            values = analysis.values[f"{metric}_{who}"][analysis.kept]
            stats.append(_bxp_stats(analysis.boxes[who][metric], values, f"{_LABEL[metric]}\n{name}"))
            colours.append(colour)
    drawn = [s for s in stats if np.isfinite(s["med"])]
    if drawn:
        parts = ax.bxp(drawn, patch_artist=True, flierprops={"markersize": 3})
        shown = [c for s, c in zip(stats, colours, strict=True) if np.isfinite(s["med"])]
        for patch, colour in zip(parts["boxes"], shown, strict=True):  # one box per drawn series
            patch.set_facecolor(colour)
            patch.set_alpha(0.5)
    ax.set_ylabel("metric")
    ax.set_title(f"Validation metrics, {int(analysis.kept.sum())} kept frames")
    fig.tight_layout()
    return save(fig, path)


def relative_count(analysis: Analysis, curves: Curves, path: Path) -> Path:
    """Fig. 10: share of kept frames reported against the threshold on the prediction's dice, by type."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for name, values in curves.relative_count.items():
        ax.plot(
            curves.thresholds,
            values,
            color=_TYPE_COLOUR[name],
            label="all reported" if name == "all" else name,
            linewidth=2 if name == "all" else 1,
        )
    _mark_thresholds(ax, analysis)
    ax.set_xlabel("threshold dice_pred,max")
    ax.set_ylabel("relative count of reported frames")
    ax.set_xlim(_zoom(analysis))
    ax.legend(loc="upper left")
    fig.tight_layout()
    return save(fig, path)


def precision_recall(analysis: Analysis, curves: Curves, path: Path) -> Path:
    """Fig. 11: pixel precision and recall of the identified error cells over the reported frames."""
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.6), sharey=True)
    for ax, (title, series) in zip(axes, (("precision", curves.precision), ("recall", curves.recall)), strict=True):
        for name, values in series.items():
            ax.plot(
                curves.thresholds, values, color=_TYPE_COLOUR[name], label=name, linewidth=2 if name == "all" else 1
            )
        _mark_thresholds(ax, analysis)
        ax.set_title(f"pixel {title}")
        ax.set_xlabel("threshold dice_pred,max")
        ax.set_xlim(_zoom(analysis))
        ax.set_ylim(0.0, 1.02)
    axes[0].legend(loc="lower left")
    fig.tight_layout()
    return save(fig, path)


def _zoom(analysis: Analysis) -> tuple[float, float]:
    """The threshold range worth showing: from a little below the lowest kept prediction dice to 1."""
    dice = analysis.values["dice_pred"][analysis.kept]
    dice = dice[np.isfinite(dice)]
    low = float(dice.min()) if len(dice) else 0.0
    return max(0.0, np.floor((low - 0.05) * 20) / 20), 1.0


FIGURES = {
    "dice_correction.png": "Fig. 8: the ground truth's dice before and after the localization correction",
    "metric_boxes.png": "Fig. 9: dice, IoM and IoS of ground truth and prediction, kept frames",
    "relative_count.png": "Fig. 10: share of kept frames reported against the threshold",
    "precision_recall.png": "Fig. 11: pixel precision and recall against the threshold",
}


def draw_all(analysis: Analysis, curves: Curves, folder: Path) -> list[Path]:
    """Every figure of :data:`FIGURES` into ``folder``."""
    return [
        dice_correction(analysis, folder / "dice_correction.png"),
        metric_boxes(analysis, folder / "metric_boxes.png"),
        relative_count(analysis, curves, folder / "relative_count.png"),
        precision_recall(analysis, curves, folder / "precision_recall.png"),
    ]
