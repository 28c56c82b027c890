"""Calibrated thresholds that a few outlying learn frames hold so low that the alarm is as good as off (issue 21).

The false-alarm-rate rule (:mod:`.calibration`) may let only so many learn frames
alarm (one of 80 at 5 % and 90 %). When more frames than that score far below
the rest, e.g. a few looking down a road the map lacks score IoS 0, the
threshold stays under them, at ~0, and the alarm never fires. The rule is right
to keep it there (those frames are clean, and a new drive meets such roads too),
but the safety engineer must be told, not find out in the field.

*Below the bulk* is measured against the clean ground truth's box plot
(:class:`~.thresholds.BoxStats` over the studied frames): a threshold is *held
down* when it lies below :data:`OFF_SHARE` of the lower whisker, i.e. a
segmentation must lose more than half the overlap every non-outlying clean frame
keeps before it alarms. The whisker alone (1.5 IQR) is no line for this: the rule
always sits at the learn drive's lowest frames, and with a map-edge tolerance most
clean frames score 1, the box has no width and every frame below 1 is an outlier,
so every study would be warned of a threshold of 0.95 as much as of one of 0.
The frames holding it down are those at or above the threshold (not let go) and
below that line; the report says what the threshold would be with them let go,
the learn frames that would then alarm, and how many learn frames the same rule
would need to allow that. The warn threshold (twice the rate, never below the
error one) is held down by the same frames when twice the rate lets them go no
more (a short drive): the warning says whether it is, as the node then WARNs as
little as it alarms; a warn threshold held down has its error one held down too.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .calibration import ALARM_METRICS, CONFIDENCE, Calibration, Metrics, frames_for, joint_share, order_threshold
from .thresholds import BoxStats, ThresholdSet

#: A threshold below this share of the clean ground truth's lower whisker is held down: the alarm is as good as off.
OFF_SHARE = 0.5
#: The frames a warning names in text (``summary.json`` lists all).
NAMED = 10
#: The longest drive (frames) searched for one that lets the same share of its frames alarm.
LONGEST = 10_000
_LABEL = {"ios": "IoS", "iom": "IoM", "dice": "dice"}


@dataclass(frozen=True)
class HeldDown:
    """One metric's error threshold held down: the bulk's lower whisker, the frames under ``OFF_SHARE`` of it that
    may not alarm (name, value), the threshold with them let go (``released``), the learn frames that would then
    alarm, the learn frames the rule needs to allow that many (if a longer drive meets no more like them), and
    those it needs to allow the same share (if it meets them as often; None: not within :data:`LONGEST`); the warn
    threshold, and whether it is held down by them too."""

    metric: str
    threshold: float
    lower_whisker: float
    frames: tuple[tuple[str, float], ...]
    released: float
    alarms: int
    frames_needed: int
    frames_at_share: int | None
    warn: float
    warn_held: bool

    def to_dict(self) -> dict:
        return {**asdict(self), "frames": [{"frame": f, "value": v} for f, v in self.frames]}


def held_down(
    metrics: Metrics, names: np.ndarray, fit: Calibration, warn: ThresholdSet, confidence: float = CONFIDENCE
) -> list[HeldDown]:
    """The metrics of ``fit`` (calibrated on the clean ``metrics`` of the frames ``names``) whose threshold is held
    down below the bulk, each with the frames holding it and whether they hold its ``warn`` threshold down too;
    empty when none is."""
    out = []
    for m in ALARM_METRICS:
        values = np.asarray(metrics[m], dtype=float)
        finite = np.isfinite(values)
        whisker = BoxStats.of(values).lower_whisker
        line = OFF_SHARE * whisker
        threshold = fit.thresholds[m]
        holding = np.flatnonzero(finite & (values >= threshold) & (values < line))
        if not math.isfinite(threshold) or len(holding) == 0:
            continue
        order = holding[np.argsort(values[holding], kind="stable")]
        released = order_threshold(values, int(np.count_nonzero(finite & (values < line))))
        alarms = joint_share(metrics, {**fit.thresholds, m: released})[0]
        frames = tuple((str(names[i]), float(values[i])) for i in order)
        needed = frames_for(alarms, fit.rate, confidence)
        at_share = frames_for_share(alarms / fit.frames, fit.rate, confidence)
        w = getattr(warn, m)
        warn_held = bool(np.any(finite & (values >= w) & (values < line)))
        out.append(HeldDown(m, threshold, whisker, frames, released, alarms, needed, at_share, w, warn_held))
    return out


def frames_for_share(share: float, rate: float, confidence: float = CONFIDENCE) -> int | None:
    """The fewest frames ``n`` of which the rule lets ``ceil(share·n)`` alarm: the drive length that lets frames go
    which a drive meets as often as this one did; None when ``share`` >= ``rate`` or not within :data:`LONGEST`."""
    if share >= rate:
        return None
    alarms = 0
    while (n := frames_for(alarms, rate, confidence)) <= LONGEST:
        share_of_n = math.ceil(share * n - 1e-9)
        if share_of_n <= alarms:
            return n
        alarms = share_of_n  # fewer cannot do: n grows with the alarms allowed
    return None


def held_down_text(held: list[dict], frames: int, rate: float, confidence: float) -> list[str]:
    """One warning a held-down metric (``held``: :meth:`HeldDown.to_dict` of a fit on ``frames`` learn frames at
    ``rate`` and ``confidence``), for ``report.md`` and ``thresholds.yaml``'s header alike."""
    lines = []
    for h in held:
        k, share = len(h["frames"]), h["alarms"] / frames
        named = ", ".join(f"{f['frame']} ({f['value']:.3f})" for f in h["frames"][:NAMED])
        named += f" and {k - NAMED} more (summary.json lists them)" if k > NAMED else ""
        lines.append(
            f"WARNING: the {_LABEL[h['metric']]} error threshold {h['threshold']:.3f} is held down by outliers, "
            f"below {OFF_SHARE:g} × the clean ground truth's lower whisker {h['lower_whisker']:.3f}: the alarm is as "
            f"good as off. {k} judged frame{'s' if k > 1 else ''} the rule may not let alarm hold it there: {named}. "
            f"Let go, the threshold would be {h['released']:.3f}, with {h['alarms']} judged frames alarmed; the rule "
            f"({100 * rate:g} % at {100 * confidence:g} % confidence) allows that from {h['frames_needed']} judged "
            f"frames on ({frames} now) if a longer drive meets no more frames like them; one that meets them as "
            f"often ({100 * share:.1f} % of its frames) {_at_share(h['frames_at_share'], share, rate)}. "
            f"{_warn(h)} Look at them: a road the map lacks, or a map that is wrong there, holds a threshold down: "
            "repair the map."
        )
    return lines


def _warn(h: dict) -> str:
    """Whether the warn threshold is held down by the same frames (at twice the rate, a short drive lets none go)."""
    head = f"The {_LABEL[h['metric']]} warn threshold {h['warn']:.3f}"
    if h["warn_held"]:
        return f"{head} is held down too: the node WARNs as little as it alarms."
    return f"{head} is not (twice the rate lets them go): the node still WARNs."


def _at_share(frames: int | None, share: float, rate: float) -> str:
    """Whether and when a drive that meets the frames as often lets them go."""
    if frames is not None:
        return f"lets them go from {frames} frames on"
    if share >= rate:
        return f"never lets them go (the rule lets less than {100 * rate:g} % of the frames alarm)"
    return f"does not let them go within {LONGEST} frames"


def held_down_summary(held: list[dict]) -> str:
    """The warning in the study's one-line summary: which thresholds are held down, "" when none is."""
    if not held:
        return ""
    named = ", ".join(
        f"{_LABEL[h['metric']]} {h['threshold']:.3f}" + (f" (warn {h['warn']:.3f} too)" if h["warn_held"] else "")
        for h in held
    )
    return f"; WARNING: error thresholds held down by outliers, the alarm as good as off: {named} (report.md)"
