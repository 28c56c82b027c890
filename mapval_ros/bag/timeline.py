"""``validate --bag --timeline``: IoS, IoM and dice over bag time, the alarm thresholds, the alarm spans shaded.

One panel per bag, one figure for the run: a perception engineer sees at a glance
where in a drive the segmentation and the map disagreed, of which kind (low IoS:
false-positive road, low IoM: false-negative road) and where the node's debounced
alarm was raised, without reading the CSV. A frame that was not validated leaves a
gap in the lines. The figure is written whole or not at all.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

from ..dataset.atomic_output import AtomicOutput
from ..runtime.alarms import Level, MetricAlarm
from .offline import FrameRow

_COLOUR = {"ios": "tab:orange", "iom": "tab:purple", "dice": "tab:blue"}
_SPAN = {Level.WARN: ("gold", "alarm raised: WARN"), Level.ERROR: ("tab:red", "alarm raised: ERROR")}
#: Panels drawn at most (a figure of more would be unreadable; the CSV has every bag).
MAX_PANELS = 8


def _spans(times: list[float], levels: list[Level]) -> list[tuple[float, float, Level]]:
    """(start, end, level) of each run of frames at one alarm level above OK, reaching halfway to the neighbours."""
    spans: list[tuple[float, float, Level]] = []
    for i, level in enumerate(levels):
        if level not in _SPAN:
            continue
        start = times[i] - (times[i] - times[i - 1]) / 2 if i > 0 else times[i]
        end = times[i] + (times[i + 1] - times[i]) / 2 if i + 1 < len(times) else times[i]
        if spans and spans[-1][2] == level and math.isclose(spans[-1][1], start):
            spans[-1] = (spans[-1][0], end, level)
        else:
            spans.append((start, end, level))
    return spans


def _thresholds(ax: Any, alarms: tuple[MetricAlarm, ...]) -> None:
    """The warn (dashed) and error (dotted) thresholds: one grey line each when the metrics share them."""
    shared = len({(a.warn, a.error) for a in alarms}) == 1
    for alarm in alarms[:1] if shared else alarms:
        colour, who = ("dimgrey", "") if shared else (_COLOUR[alarm.metric], f"{alarm.label} ")
        for value, style, level in ((alarm.warn, "--", "warn"), (alarm.error, ":", "error")):
            ax.axhline(value, color=colour, linestyle=style, linewidth=0.9, label=f"{who}{level} {value:g}")


def write_timeline(bags: list[tuple[str, list[FrameRow]]], alarms: tuple[MetricAlarm, ...], path: Path) -> int:
    """Draw the bags' frames into the PNG ``path``; the number of panels drawn (at most :data:`MAX_PANELS`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [(name, rows) for name, rows in bags if rows][:MAX_PANELS]
    fig, axes = plt.subplots(len(shown), 1, figsize=(10, 2.8 * len(shown) + 0.5), squeeze=False)
    for ax, (name, rows) in zip(axes[:, 0], shown, strict=True):
        t0 = rows[0].stamp_ns
        times = [(row.stamp_ns - t0) / 1e9 for row in rows]
        for start, end, level in _spans(times, [row.alarm_level for row in rows]):
            colour, label = _SPAN[level]
            ax.axvspan(start, end, color=colour, alpha=0.25, linewidth=0, label=label)
        for alarm in alarms:
            values = [getattr(row.metrics, alarm.metric) if row.metrics else math.nan for row in rows]
            ax.plot(times, values, marker=".", color=_COLOUR[alarm.metric], label=alarm.label, linewidth=1.2)
        _thresholds(ax, alarms)
        for time_s, row in zip(times, rows, strict=True):  # what was raised, where it was raised
            if row.raised:
                text = "\n".join(f"raised: {alarm}" for alarm in row.raised)
                ax.annotate(text, (time_s, 0.04), fontsize=7, ha="left", va="bottom", color="dimgrey")
        raised = sum(len(row.raised) for row in rows)
        ax.set_title(f"{name}: {len(rows)} frames, {raised} alarm(s) raised", fontsize=10)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(times[0] - 0.5, times[-1] + 0.5)
        ax.set_ylabel("metric")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("bag time from the first frame (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(unique.values(), unique.keys(), loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.35 / (2.8 * len(shown) + 0.5), 1, 1))
    with AtomicOutput(path) as out:
        assert isinstance(out.file, io.TextIOWrapper)
        fig.savefig(out.file.buffer, format="png", dpi=100)
        out.commit()
    plt.close(fig)
    return len(shown)
