"""A whole study: compute the frames not yet done, then every output from all the records."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..dataset import FrameRef
from ..errors import DatasetError
from ..progress import Progress
from ..signals import StopSignals
from . import examples, executors, plots, report
from .analysis import Analysis
from .config import StudyConfig
from .roads import write_roads_csv
from .store import ResultStore


@dataclass(frozen=True)
class StudyOptions:
    """How to run a study (none of these changes a frame's result)."""

    executor: str = "process"
    workers: int = 1
    scheduler: str | None = None
    resume: bool = False
    min_dice: float | None = None
    examples: int = 3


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
) -> int:
    """Compute, store and report; returns the exit code (128 + signal when stopped, with the records kept)."""
    executors.check(options.executor, options.workers, options.scheduler)
    out.mkdir(parents=True, exist_ok=True)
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
    analysis = Analysis(records, options.min_dice)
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
    report.write_thresholds(
        analysis, config.grid, config.occluders, config.roi, inputs["dataset"], out / "thresholds.yaml"
    )
    report.write_report(report.report_markdown(data, shown), out / "report.md")
    b, a = analysis.dice_change()
    e = data["rates"]["error"]["kept"]
    print(
        f"{out}: {len(records)} frames ({store.resumed} resumed), {data['frames']['studied']} studied, "
        f"{data['frames']['dropped_ground']} dropped (ground), {data['frames']['unusable']} unusable; "
        f"dice {b.mean:.2f} ± {b.std:.2f} → {a.mean:.2f} ± {a.std:.2f}; {data['frames']['kept']} kept; "
        f"error thresholds dice {analysis.error.dice:.3f} / IoS {analysis.error.ios:.3f} / IoM "
        f"{analysis.error.iom:.3f} report {e['reported']} of {e['frames']} kept frames"
    )
    return 0
