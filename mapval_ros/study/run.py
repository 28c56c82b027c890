"""A whole study: compute the frames not yet done, then every output from all the records."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..dataset import FrameRef
from ..errors import DatasetError
from ..progress import Progress
from ..signals import StopSignals
from . import examples, executors, learned_roi, plots, report
from .analysis import Analysis
from .config import StudyConfig
from .record import FrameRecord
from .repair import REPAIRED_MAP, Repair, repair_map, why_not
from .repair_report import repair_markdown, repair_summary
from .roads import write_roads_csv
from .store import ResultStore
from .threshold_report import write_thresholds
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


#: The study's warnings; the command line words them (``mapval study: warning: ...``).
_log = logging.getLogger(__name__)


def _warn(message: str) -> None:
    _log.warning(message)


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
    (``repaired/<fold>/``): the report is of the repaired map, as the node will
    run with it on roads the repair may not have seen. Applying another
    study's thresholds (``--thresholds FILE``), the frames are judged on the map as
    given: a repair learnt from them must not flatter their own figures, so it is
    written for later drives only.
    """
    executors.check(options.executor, options.workers, options.scheduler)
    out.mkdir(parents=True, exist_ok=True)
    if config.roi is None and options.thresholds.recipe != FILE:  # an applied set holds for its own ROI
        ResultStore.refuse_taken(out, options.resume)  # before roi.png replaces another study's
        roi = learned_roi.learn_from_frames(frames, predictions, config.label_encoding)
        if roi is not None:
            learned_roi.write_roi(roi, out / learned_roi.FILE)
            config = replace(config, roi=out / learned_roi.FILE)
            inputs = {**inputs, "roi_learned": learned_roi.FILE}
    computed = _compute(config, frames, predictions, out, options)
    if isinstance(computed, int):
        return StudyEnd(computed)
    records, resumed = computed
    repaired: Repair | None = None
    given = records
    if options.repair:
        reason = why_not(config)
        if reason is not None:
            _warn(f"the map is not repaired: {reason}")
        elif any(r.studied for r in records):
            repaired = repair_map(config, frames, records, out)
            if options.thresholds.applied is None:
                judged = _judge_folds(config, frames, predictions, repaired, options)
                if isinstance(judged, int):
                    return StudyEnd(judged)
                records = judged
                config = replace(config, maps=(repaired.path,))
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
        data["repair"] = repair_summary(repaired, given, records)
    report.write_frames_csv(analysis, out / "frames.csv")
    write_roads_csv(analysis.studied_records, out / "roads.csv")
    report.write_summary(data, out / "summary.json")
    write_thresholds(analysis, data, config.grid, config.occluders, config.roi, out / "thresholds.yaml")
    text = report.report_markdown(data, shown)
    report.write_report(text + repair_markdown(data["repair"]) if repaired is not None else text, out / "report.md")
    b, a = analysis.dice_change()
    e = data["rates"]["error"]["studied"]
    clean = data["false_alarms"]["ground_truth"][options.thresholds.recipe]
    summary = (
        f"{out}: {len(records)} frames ({resumed} resumed), {data['frames']['studied']} studied, "
        f"{data['frames']['dropped_ground']} dropped (ground), {data['frames']['unusable']} unusable; "
        f"dice {b.mean:.2f} ± {b.std:.2f} → {a.mean:.2f} ± {a.std:.2f}; {data['frames']['kept']} kept; "
        f"error thresholds ({analysis.error.source}) dice {analysis.error.dice:.3f} / IoS {analysis.error.ios:.3f} / "
        f"IoM {analysis.error.iom:.3f} report {e['reported']} of {e['frames']} studied frames and alarm on "
        f"{clean['alarms']} of their ground truths" + (f"; {repaired.line()}" if repaired is not None else "")
    )
    return StudyEnd(0, summary)


def _judge_folds(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    repaired: Repair,
    options: StudyOptions,
) -> list[FrameRecord] | int:
    """Each fold's frames studied on the map repaired without them (:data:`~.repair.FOLDS` says why): their
    records, or the exit code when stopped."""
    records: list[FrameRecord] = []
    for fold in repaired.folds:
        judged = replace(config, maps=(fold.folder / REPAIRED_MAP,))
        held_out = [f for f in frames if f.name in fold.frames]
        computed = _compute(judged, held_out, predictions, fold.folder, options)
        if isinstance(computed, int):
            return computed
        records += computed[0]
    return records


def _compute(
    config: StudyConfig, frames: Sequence[FrameRef], predictions: dict[str, Path], out: Path, options: StudyOptions
) -> tuple[list[FrameRecord], int] | int:
    """The records of ``frames`` in the store in ``out`` (computing those not there) and how many were there
    already, or the exit code when stopped."""
    store = ResultStore(out, config.key(), options.resume)
    try:
        todo = [
            (f, str(predictions[f.name]) if f.name in predictions else None)
            for f in frames
            if f.name not in store.records
        ]
        bar = Progress(len(frames), label="study")
        bar.update(store.resumed)
        with StopSignals() as stop:
            try:
                for record in executors.run_tasks(
                    config,
                    todo,
                    options.executor,
                    options.workers,
                    options.scheduler,
                    lambda: stop.received is not None,
                ):
                    store.add(record)
                    bar.update()
            finally:
                bar.close()
        if stop.received is not None:
            _warn(
                f"stopped by {stop.name}: {len(store.records)} of {len(frames)} frames done, stored in "
                f"{store.path}; run again with --resume to finish"
            )
            return stop.exit_code
    finally:
        store.close()
    names = {f.name for f in frames}
    return [r for name, r in store.records.items() if name in names], store.resumed
