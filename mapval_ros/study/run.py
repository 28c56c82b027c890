"""A whole study: compute the frames not yet done, then every output from all the records."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..dataset import FrameRef
from ..errors import DatasetError, Worded
from ..progress import Progress
from ..signals import StopSignals
from . import examples, executors, learned_roi, plots, report
from .analysis import Analysis
from .config import StudyConfig
from .frame import FrameViews
from .held_down import held_down_summary
from .record import FrameRecord
from .repair import REPAIRED_MAP, Repair, repair_map, why_not
from .repair_report import repair_markdown, repair_summary
from .roads import write_roads_csv
from .store import ResultStore
from .threshold_report import write_thresholds, written_held_down
from .threshold_sets import FILE, ThresholdChoice


@dataclass(frozen=True)
class StudyOptions:
    """How to run a study (none of these changes a frame's result)."""

    executor: str = "process"
    workers: int = 1
    scheduler: str | None = None
    resume: bool = False
    min_dice: float | None = None
    examples: int = 3
    thresholds: ThresholdChoice = field(default_factory=ThresholdChoice)
    repair: bool = True


@dataclass(frozen=True)
class StudyEnd:
    """How a study ended: its exit code and, when it finished, the one line that sums it up (for the caller to
    show: the command line prints it)."""

    exit_code: int
    summary: str | None = None


#: The study's warnings; the command line words them (``mapval study: warning: ...``, flags for parameters).
_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Pass:
    """One pass over the frames: their records, how many of them the store held already, and the views of the
    frames it studied (kept for the map repair and the second pass only)."""

    records: list[FrameRecord]
    resumed: int
    views: dict[str, FrameViews]


def run_study(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    out: Path,
    options: StudyOptions,
    inputs: dict,
) -> StudyEnd:
    """Compute, store and report; the exit code is 128 + signal when stopped (with the records kept), else 0.

    With ``options.repair`` the frames are studied on the given map first
    (``frames.jsonl``), the map is repaired from them (:mod:`.repair`) and they
    are studied again, each fold of them on the map repaired from the others
    (``repaired/<fold>/``), from the views of the first pass
    (:class:`~.frame.FrameViews`): the report is of the repaired map, as the node
    will run with it on roads the repair may not have seen. Applying another study's
    thresholds (``--thresholds FILE``), the frames are judged on the map as
    given: a repair learnt from them must not flatter their own figures, so it is
    written for later drives only.
    """
    with executors.Workers(options.executor, options.workers, options.scheduler) as workers:  # checked: none started
        out.mkdir(parents=True, exist_ok=True)
        config, inputs = _learn_roi(config, frames, predictions, out, options, inputs)
        repairs = options.repair and why_not(config) is None
        second = repairs and options.thresholds.applied is None
        given = _compute(config, frames, predictions, out, options, workers, {}, keep=repairs)
        if isinstance(given, int):
            return StudyEnd(given)
        studied, repaired = given, None
        if options.repair:
            reason = why_not(config)
            if reason is not None:
                _log.warning("the map is not repaired: %s", reason)
            elif any(r.studied for r in given.records):
                repaired = repair_map(config, frames, given.records, given.views, out)
                if second:
                    again = _judge_folds(config, frames, predictions, repaired, options, workers, given.views)
                    if isinstance(again, int):
                        return StudyEnd(again)
                    studied, config = again, replace(config, maps=(repaired.path,))
    return StudyEnd(0, _report(config, frames, predictions, out, options, inputs, given, studied, repaired))


def _judge_folds(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    repaired: Repair,
    options: StudyOptions,
    workers: executors.Workers,
    views: dict[str, FrameViews],
) -> _Pass | int:
    """Each fold's frames studied on the map repaired without them (:data:`~.repair.FOLDS` says why), from the
    first pass's ``views``: their records as one pass, or the exit code when stopped."""
    records: list[FrameRecord] = []
    resumed = 0
    for fold in repaired.folds:
        judged = replace(config, maps=(fold.folder / REPAIRED_MAP,))
        if options.resume and ResultStore.discard_other(fold.folder, judged.key()):
            _log.warning(
                "%s was repaired from other frames than its records were judged on: its frames are judged again",
                fold.folder / REPAIRED_MAP,
            )
        held_out = [f for f in frames if f.name in fold.frames]
        computed = _compute(judged, held_out, predictions, fold.folder, options, workers, views, keep=False)
        if isinstance(computed, int):
            return computed
        records += computed.records
        resumed += computed.resumed
    return _Pass(records, resumed, {})


def _learn_roi(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    out: Path,
    options: StudyOptions,
    inputs: dict,
) -> tuple[StudyConfig, dict]:
    """The config and inputs with the ROI learnt from the predictions when none is given (an applied
    threshold set holds for its own ROI)."""
    if config.roi is not None or options.thresholds.recipe == FILE:
        return config, inputs
    ResultStore.refuse_taken(out, options.resume)  # before roi.png replaces another study's
    roi = learned_roi.learn_from_frames(frames, predictions, config.label_encoding)
    if roi is None:
        return config, inputs
    learned_roi.write_roi(roi, out / learned_roi.FILE)
    return replace(config, roi=out / learned_roi.FILE), {**inputs, "roi_learned": learned_roi.FILE}


def _report(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    out: Path,
    options: StudyOptions,
    inputs: dict,
    given: _Pass,
    studied: _Pass,
    repaired: Repair | None,
) -> str:
    """Every output from the records of ``studied`` (the repaired map's, or ``given``); the summary line."""
    records = studied.records
    analysis = Analysis(records, options.min_dice, options.thresholds)
    if not analysis.studied.any():
        reasons = "; ".join(f"{f}: {r}" for f, r in analysis.unusable[:3])
        raise DatasetError(
            f"no frame could be studied ({len(analysis.dropped_ground)} dropped for the label ground, "
            f"{len(analysis.unusable)} unusable{': ' + reasons if reasons else ''})"
        )
    curves = analysis.curves()
    plots.draw_all(analysis, curves, out)
    shown = examples.draw_worst(config, analysis, frames, predictions, out, options.examples)
    data = report.summary(analysis, curves, inputs)
    if repaired is not None:
        data["repair"] = repair_summary(repaired, given.records, records)
    report.write_frames_csv(analysis, out / "frames.csv")
    write_roads_csv(analysis.studied_records, out / "roads.csv")
    report.write_summary(data, out / "summary.json")
    write_thresholds(analysis, data, config, out / "thresholds.yaml")
    text = report.report_markdown(data, shown)
    report.write_report(text + repair_markdown(data["repair"]) if repaired is not None else text, out / "report.md")
    b, a = analysis.dice_change()
    e = data["rates"]["error"]["studied"]
    clean = data["false_alarms"]["ground_truth"][options.thresholds.recipe]
    return (
        f"{out}: {len(records)} frames ({given.resumed} resumed), {data['frames']['studied']} studied, "
        f"{data['frames']['dropped_ground']} dropped (ground), {data['frames']['unusable']} unusable; "
        f"dice {b.mean:.2f} ± {b.std:.2f} → {a.mean:.2f} ± {a.std:.2f}; {data['frames']['kept']} kept; "
        f"error thresholds ({analysis.error.source}) dice {analysis.error.dice:.3f} / IoS {analysis.error.ios:.3f} / "
        f"IoM {analysis.error.iom:.3f} report {e['reported']} of {e['frames']} judged frames "
        f"({data['frames']['not_judged']} not judged: no map road near) and alarm on {clean['alarms']} of their "
        "ground truths"
        + (f"; {repaired.line()}" if repaired is not None else "")
        + held_down_summary(written_held_down(data["false_alarms"]))
    )


def _compute(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    out: Path,
    options: StudyOptions,
    workers: executors.Workers,
    views: dict[str, FrameViews],
    keep: bool,
) -> _Pass | int:
    """A pass over ``frames`` with the store in ``out`` (computing the frames not there), or the exit code when
    stopped. ``views`` are those of a first pass to compute from (none for a first pass); with ``keep`` the pass
    returns the views of the frames it studied (for the map repair and a second pass to come)."""
    store = ResultStore(out, config.key(), options.resume)
    kept: dict[str, FrameViews] = {}
    try:
        todo = [
            (f, str(predictions[f.name]) if f.name in predictions else None, views.get(f.name))
            for f in frames
            if f.name not in store.records
        ]
        bar = Progress(len(frames), label="study")
        bar.update(store.resumed)
        with StopSignals() as stop:
            try:
                for record, frame_views in workers.run(config, todo, lambda: stop.received is not None):
                    store.add(record)
                    if keep and frame_views is not None:
                        kept[record.frame] = frame_views
                    bar.update()
            finally:
                bar.close()
        if stop.received is not None:
            _log.warning(
                Worded(
                    f"stopped by {stop.name}: {len(store.records)} of {len(frames)} frames done, stored in "
                    f"{store.path}; run again with {{resume}} to finish",
                    ("resume",),
                )
            )
            return stop.exit_code
    finally:
        store.close()
    # In the frames' order, not the order workers finished them: every figure summed over the records is then the
    # same from run to run.
    return _Pass([store.records[f.name] for f in frames if f.name in store.records], store.resumed, kept)
