"""What ``mapval demo`` saw on ``/diagnostics``: each frame's status, every alarm raised and cleared, mean metrics.

The validator's status message lists one ``"<meaning>: ..."`` part per raised
alarm (:mod:`mapval_ros.runtime.alarms`); comparing each validated frame's list
with the previous one's gives the alarms raised and cleared, and at which frame.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..runtime.alarms import Level, default_alarms
from ..runtime.frame import METRIC_KEYS
from ..validation.metrics import metrics_text
from .demo_plan import DemoPlan

#: One raised alarm in a validation status's message ("false-positive road: IoS 0.78 < 0.85", parts joined by
#: "; "): its meaning, the metric and value against the threshold of its level (WARN's, or ERROR's, lower).
_ALARM_PART = re.compile(
    r"(?P<meaning>{}): (?P<text>(?P<label>\S+) \S+ (?:<|>=) (?P<threshold>[0-9.]+))".format(
        "|".join(re.escape(a.meaning) for a in default_alarms())
    )
)


@dataclass
class DemoSummary:
    bag: str
    map_file: str
    segmentation_topic: str
    frames_in_bag: int
    frames_processed: int = 0
    frames_validated: int = 0
    frames_dropped: int = 0
    alarms_raised: int = 0
    #: One entry per alarm raised (an alarm that goes from WARN to ERROR is raised again): alarm, metric and
    #: value against its threshold, frame index, stamp.
    raised: list[dict] = field(default_factory=list)
    alarms_cleared: int = 0
    cleared: list[dict] = field(default_factory=list)
    mean_ios: float = math.nan
    mean_iom: float = math.nan
    mean_dice: float = math.nan
    overlays_written: int = 0
    out: str = ""
    frames: list[dict] = field(default_factory=list)

    def lines(self) -> list[str]:
        def at(event: dict) -> str:
            return f"frame {event['frame']} ({event['stamp']})" if event["frame"] is not None else event["stamp"]

        return [
            f"mapval demo: {self.bag} against {self.map_file} ({self.segmentation_topic})",
            f"  frames: {self.frames_in_bag} in the bag, {self.frames_processed} processed, "
            f"{self.frames_validated} validated, {self.frames_dropped} dropped",
            f"  alarms raised: {self.alarms_raised}",
            *(f"    {event['alarm']} at {at(event)}: {event['message']}" for event in self.raised),
            f"  alarms cleared: {self.alarms_cleared}",
            *(f"    {event['alarm']} at {at(event)}" for event in self.cleared),
            f"  mean {metrics_text(self.mean_ios, self.mean_iom, self.mean_dice)}",
            f"  overlays: {self.overlays_written} PNG in {Path(self.out) / 'overlays'}",
            f"  summary: {Path(self.out) / 'summary.json'}",
        ]


def active_alarms(message: str) -> dict[str, re.Match]:
    """The alarms a validation status reports as raised, by meaning: its message lists one
    ``"<meaning>: ..."`` part per raised alarm, joined by ``"; "`` (an OK frame's message names none)."""
    return {match["meaning"]: match for match in map(_ALARM_PART.match, message.split("; ")) if match}


class DemoRecord:
    """Folds the validator's statuses into a :class:`DemoSummary`: frames by stamp, alarms raised and cleared."""

    def __init__(self, plan: DemoPlan, summary: DemoSummary) -> None:
        self.plan = plan
        self.summary = summary
        self.frames: dict[str, dict] = {}
        self._active: dict[str, re.Match] = {}

    def add(self, stamp: str, level: Level, message: str, values: dict[str, str]) -> None:
        """One validation status, stamped ``stamp`` (``sec.nanosec``), with its key/values."""
        # A frame's status; the 1 Hz STALE republish repeats the last frame's values under a wall-clock stamp.
        if level is Level.STALE or "frames_processed" not in values or "latency_ms" not in values:
            return
        summary = self.summary
        frame = self.plan.frame_of(stamp)
        self.frames[stamp] = {
            "frame": frame,
            "name": values.get("frame_name", ""),
            "stamp": stamp,
            "level": level.name,
            "message": message,
            **{k: float(values[k]) for k in METRIC_KEYS if k in values},
        }
        summary.frames_processed = int(values["frames_processed"])
        summary.frames_validated = int(values["frames_validated"])
        summary.frames_dropped = int(values["frames_dropped"])
        summary.alarms_raised = int(values.get("alarms_raised", summary.alarms_raised))
        if "ios" not in values:
            return
        # a validated frame: the alarms it lists against the last validated one's
        active = active_alarms(message)
        for meaning, part in active.items():
            before = self._active.get(meaning)
            # new, or now at the lower (ERROR) threshold: raised; back at WARN's is ERROR clearing
            if before is None or float(part["threshold"]) < float(before["threshold"]):
                summary.raised.append(
                    {"alarm": meaning, "metric": part["label"], "frame": frame, "stamp": stamp, "message": part["text"]}
                )
        for meaning in [m for m in self._active if m not in active]:
            summary.alarms_cleared += 1
            summary.cleared.append({"alarm": meaning, "frame": frame, "stamp": stamp})
        self._active = active

    def finish(self, out: Path) -> DemoSummary:
        """The summary with its frames in stamp order and the mean metrics, written to ``out/summary.json``."""
        summary = self.summary
        summary.frames = sorted(self.frames.values(), key=lambda f: f["stamp"])
        for key in ("ios", "iom", "dice"):
            numbers = [f[key] for f in summary.frames if key in f and math.isfinite(f[key])]
            setattr(summary, f"mean_{key}", float(np.mean(numbers)) if numbers else math.nan)
        (out / "summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
        return summary
