"""A whole study: compute the frames not yet done, then every output from all the records."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..dataset import FrameRef
from ..dataset.atomic_output import StopSignals
from ..errors import DatasetError
from ..progress import Progress
from . import examples, executors, learned_roi, plots, report
from .analysis import Analysis
from .config import StudyConfig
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


def _warn(message: str) -> None:
    print(f"mapval study: warning: {message}", file=sys.stderr)


def run_study(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    predictions: dict[str, Path],
    out: Path,
    options: StudyOptions,
    inputs: dict,
) -> int:
    """Compute, store and report; returns the exit code (128 + signal when stopped, with the records kept)."""
    executors.check(options.executor, options.workers, options.scheduler)
    out.mkdir(parents=True, exist_ok=True)
    if config.roi is None and options.thresholds.recipe != FILE:  # an applied set holds for its own ROI
        ResultStore.refuse_taken(out, options.resume)  # before roi.png replaces another study's
        roi = learned_roi.learn_from_frames(frames, predictions, config.label_encoding)
        if roi is not None:
            learned_roi.write_roi(roi, out / learned_roi.FILE)
            config = replace(config, roi=out / learned_roi.FILE)
            inputs = {**inputs, "roi_learned": learned_roi.FILE}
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
    records = [r for name, r in store.records.items() if name in names]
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
    report.write_frames_csv(analysis, out / "frames.csv")
    write_roads_csv(analysis.studied_records, out / "roads.csv")
    report.write_summary(data, out / "summary.json")
    write_thresholds(analysis, data, config.grid, config.occluders, config.roi, out / "thresholds.yaml")
    report.write_report(report.report_markdown(data, shown), out / "report.md")
    b, a = analysis.dice_change()
    e = data["rates"]["error"]["studied"]
    clean = data["false_alarms"]["ground_truth"][options.thresholds.recipe]
    print(
        f"{out}: {len(records)} frames ({store.resumed} resumed), {data['frames']['studied']} studied, "
        f"{data['frames']['dropped_ground']} dropped (ground), {data['frames']['unusable']} unusable; "
        f"dice {b.mean:.2f} ± {b.std:.2f} → {a.mean:.2f} ± {a.std:.2f}; {data['frames']['kept']} kept; "
        f"error thresholds ({analysis.error.source}) dice {analysis.error.dice:.3f} / IoS {analysis.error.ios:.3f} / "
        f"IoM {analysis.error.iom:.3f} report {e['reported']} of {e['frames']} studied frames and alarm on "
        f"{clean['alarms']} of their ground truths"
    )
    return 0
