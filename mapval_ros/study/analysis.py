"""Everything the study concludes from its per-frame records: the numbers behind every table and figure.

Populations: *studied* frames (not dropped by cleaning, not unusable) and among
them the *kept* ones (ground-truth dice after correction above the cut,
:func:`~.thresholds.kept_frames`). The boxes and the paper's thresholds come from
the kept frames' ground truth, the false-alarm-rate thresholds from every studied
frame's (:mod:`.calibration`); the curves and precision/recall are over the kept
frames, and the rates also over every studied frame (what a node would meet on
the whole drive). Frames are reported by the node's rule (:func:`~.classify.node_types`).
A studied frame with no map road near its pose is *not judged* (:mod:`~mapval_ros.map.coverage`), as the
node judges it: never reported, and out of the false-alarm-rate fit and of every rate.

A prediction *has a true error* when it differs from its ground truth on at
least :data:`TRUE_ERROR_M2` of BEV ground; the others *agree with the ground
truth*, and reporting one of them is a false alarm caused by the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .calibration import ALARM_METRICS, CrossValidation, cross_validate, joint_share, sequence_of
from .classify import BOTH, DICE, FN, FP, NONE, error_types, node_types, reported_below
from .cleaning import DROPPED_GROUND
from .held_down import held_down
from .pixels import ratio
from .record import STUDIED, UNUSABLE, FrameRecord
from .threshold_sets import FILE, PAPER, RATE, ThresholdChoice, paper_fit, rate_fit, rate_sets
from .thresholds import METRICS, BoxStats, ThresholdSet, kept_frames, threshold_sets

TRUE_ERROR_M2 = 5.0
#: The thresholds the curves are drawn against (dice_pred,max).
CURVE_THRESHOLDS = np.round(np.linspace(0.0, 1.0, 201), 3)
_COUNTS = ("ident_fp", "ident_fn", "true_fp", "true_fn", "hit_fp", "hit_fn")


def _column(records: list[FrameRecord], name: str) -> np.ndarray:
    return np.array([r.number(name) for r in records], dtype=float)


@dataclass(frozen=True)
class Rates:
    """How many frames of a population one threshold set reports, by type and by whether the prediction is wrong."""

    frames: int
    reported: int
    by_type: dict[str, int]
    with_true_error: int
    with_true_error_reported: int
    agreeing: int
    agreeing_reported: int

    def to_dict(self) -> dict:
        return {
            **self.__dict__,
            "reported_share": _share(self.reported, self.frames),
            "detection_rate": _share(self.with_true_error_reported, self.with_true_error),
            "false_alarm_rate": _share(self.agreeing_reported, self.agreeing),
        }


def _share(part: int, whole: int) -> float:
    return part / whole if whole else math.nan


@dataclass(frozen=True)
class Curves:
    """Against the threshold ``t`` on the prediction's dice: relative count reported (per type) and pixel
    precision and recall over the reported frames (overall and per type)."""

    thresholds: np.ndarray
    relative_count: dict[str, np.ndarray]
    precision: dict[str, np.ndarray]
    recall: dict[str, np.ndarray]


class Analysis:
    """The records of a study (sorted by frame name) and what follows from them."""

    def __init__(
        self, records: list[FrameRecord], min_dice: float | None = None, choice: ThresholdChoice | None = None
    ) -> None:
        self.records = sorted(records, key=lambda r: r.frame)
        dropped = np.array([r.dropped for r in self.records], dtype=object)
        self.names = np.array([r.frame for r in self.records], dtype=object)
        self.dropped_ground = list(self.names[dropped == DROPPED_GROUND])
        self.unusable = [(r.frame, r.note) for r in self.records if r.dropped == UNUSABLE]
        self.studied = dropped == STUDIED
        self.judged = np.array([r.judged for r in self.records], dtype=bool)
        self.not_judged = [(r.frame, r.not_judged or "") for r in self.records if r.studied and not r.judged]
        self.values = {
            name: _column(self.records, name)
            for name in (
                "dice_before",
                "dice_gt",
                "ios_gt",
                "iom_gt",
                "dice_pred",
                "ios_pred",
                "iom_pred",
                "corrected",
                "cell_area_m2",
                *(f"{c}_cells" for c in _COUNTS),
            )
        }
        v = self.values
        dice_gt = np.where(self.studied, v["dice_gt"], np.nan)
        self.kept, self.cut = kept_frames(dice_gt, min_dice)
        self.boxes = {who: {m: BoxStats.of(v[f"{m}_{who}"][self.kept]) for m in METRICS} for who in ("gt", "pred")}
        self.choice = choice if choice is not None else ThresholdChoice()
        self._fit_sets(min_dice)
        self.types = {
            s: np.where(self.judged, node_types(v["dice_pred"], v["ios_pred"], v["iom_pred"], s), "")
            for pair in self.sets.values()
            for s in pair
        }
        area = np.nan_to_num(v["cell_area_m2"])
        self.true_error = (v["true_fp_cells"] + v["true_fn_cells"]) * area >= TRUE_ERROR_M2

    def _fit_sets(self, min_dice: float | None) -> None:
        """Both recipes' sets (and the applied one), the set written, and each error set's false-alarm rate on
        the clean ground truth of the judged frames: fitted, and cross-validated over sequences."""
        v = self.values
        clean = {m: v[f"{m}_gt"][self.judged] for m in ALARM_METRICS}
        rate_error, rate_warn, self.calibration = rate_sets(clean, self.choice.rate)
        self.held_down = held_down(clean, self.names[self.judged], self.calibration, rate_warn)
        self.sets: dict[str, tuple[ThresholdSet, ThresholdSet]] = {
            RATE: (rate_error, rate_warn),
            PAPER: threshold_sets(self.boxes["gt"]),
        }
        if self.choice.applied is not None:
            self.sets[FILE] = self.choice.applied
        self.error, self.warn = self.sets[self.choice.recipe]
        self.clean_alarms = {
            name: joint_share(clean, {m: getattr(pair[0], m) for m in ALARM_METRICS})
            for name, pair in self.sets.items()
        }
        sequences = np.array([sequence_of(str(n)) for n in self.names[self.judged]], dtype=object)
        dice_gt = clean["dice"]
        self.cross_validation: dict[str, CrossValidation] = {
            RATE: cross_validate(sequences, clean, rate_fit(clean, self.choice.rate)),
            PAPER: cross_validate(sequences, clean, paper_fit(dice_gt, clean, min_dice)),
        }

    @property
    def studied_records(self) -> list[FrameRecord]:
        return [self.records[i] for i in np.flatnonzero(self.studied)]

    def reported(self, threshold_set: ThresholdSet) -> np.ndarray:
        """Each frame as the node judges it against a set (:func:`~.classify.node_types`): ``none``, ``fp``, ``fn``,
        ``fp+fn``, ``dice``; ``""`` for frames not studied or not judged."""
        return self.types[threshold_set]

    def dice_change(self) -> tuple[BoxStats, BoxStats]:
        """The ground truth's dice before and after the correction, over the studied frames (paper Fig. 8)."""
        return (
            BoxStats.of(self.values["dice_before"][self.studied]),
            BoxStats.of(self.values["dice_gt"][self.studied]),
        )

    def rates(self, threshold_set: ThresholdSet, population: np.ndarray) -> Rates:
        """The rates over the judged frames of ``population``."""
        population = population & self.judged
        types = self.types[threshold_set][population]
        reported = types != NONE
        truth = self.true_error[population]
        return Rates(
            int(population.sum()),
            int(reported.sum()),
            {t: int((types == t).sum()) for t in (FP, FN, BOTH, DICE)},
            int(truth.sum()),
            int((truth & reported).sum()),
            int((~truth).sum()),
            int((~truth & reported).sum()),
        )

    def curves(self) -> Curves:
        """Relative count and precision/recall against ``dice_pred,max`` over the kept judged frames, typed with the
        error set's IoS and IoM thresholds."""
        v = self.values
        frames = self.kept & self.judged & np.isfinite(v["dice_pred"])
        dice = v["dice_pred"][frames]
        types = error_types(dice, v["ios_pred"][frames], v["iom_pred"][frames], replace(self.error, dice=math.inf))
        order = np.argsort(dice, kind="stable")
        below = reported_below(dice, CURVE_THRESHOLDS)
        total = max(int((self.kept & self.judged).sum()), 1)

        def cumulative(x: np.ndarray) -> np.ndarray:
            return np.concatenate([[0.0], np.cumsum(x[order])])[below]

        counts = {c: v[f"{c}_cells"][frames] for c in _COUNTS}
        has_fp = (types == FP) | (types == BOTH)
        has_fn = (types == FN) | (types == BOTH)
        relative = {"all": below / total}
        relative.update({t: cumulative((types == t).astype(float)) / total for t in (FP, FN, BOTH)})
        precision, recall = {}, {}
        for name, hit, ident, true in (
            (
                "all",
                counts["hit_fp"] + counts["hit_fn"],
                counts["ident_fp"] + counts["ident_fn"],
                counts["true_fp"] + counts["true_fn"],
            ),
            (FP, counts["hit_fp"] * has_fp, counts["ident_fp"] * has_fp, counts["true_fp"] * has_fp),
            (FN, counts["hit_fn"] * has_fn, counts["ident_fn"] * has_fn, counts["true_fn"] * has_fn),
        ):
            precision[name] = ratio(cumulative(hit), cumulative(ident))
            recall[name] = ratio(cumulative(hit), cumulative(true))
        return Curves(CURVE_THRESHOLDS, relative, precision, recall)

    def pixel_scores(self, threshold_set: ThresholdSet) -> dict[str, dict[str, float]]:
        """Pixel precision and recall over the kept judged frames the set reports: overall and per error type."""
        v = self.values
        types = self.types[threshold_set]
        out = {}
        for name, sel, hit, ident, true in (
            ("all", types != NONE, ("hit_fp", "hit_fn"), ("ident_fp", "ident_fn"), ("true_fp", "true_fn")),
            (FP, (types == FP) | (types == BOTH), ("hit_fp",), ("ident_fp",), ("true_fp",)),
            (FN, (types == FN) | (types == BOTH), ("hit_fn",), ("ident_fn",), ("true_fn",)),
        ):
            frames = self.kept & self.judged & sel

            def total(columns: tuple[str, ...]) -> float:
                return float(sum(v[f"{c}_cells"][frames].sum() for c in columns))  # noqa: B023 - called in this iteration

            out[name] = {
                "frames": int(frames.sum()),
                "precision": float(ratio(total(hit), total(ident))),
                "recall": float(ratio(total(hit), total(true))),
            }
        return out
