"""``mapval localize``: correct each frame's GPS pose against its ground truth (paper Sec. III), write ``poses.csv``.

As in the paper, the reference segmentation is the ground truth (gtFine
labelIds): it should match the map up to the map's own errors, so the pose that
fits it best is the pose at which the predictions of the same frame are then
validated (``mapval validate --poses``, or ``--correct`` in one go).

Frames are checked and skipped as ``validate`` does; ``poses.csv`` appears
complete or not at all, and SIGINT or SIGTERM keep the frames done.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..dataset.atomic_output import AtomicOutput, StopSignals
from ..errors import DatasetError, MapvalError
from ..localize.poses import PosesWriter
from ..map import open_map
from ..progress import Progress
from .command import add_command
from .dataset_args import add_dataset_options, add_search_options, open_dataset_run

if TYPE_CHECKING:
    from ..localize import LocalizationResult


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "localize",
        run,
        help="correct GPS poses by fitting the map to the ground truth; write poses.csv",
        description="For every frame, search the pose within --search-radius of the GPS fix whose map best fits the "
        "ground-truth segmentation (dice), and write one poses.csv row: the corrected pose, the shift, "
        "dice before and after, and a confidence (low where the road does not fix the position).",
    )
    add_dataset_options(parser)
    add_search_options(parser)
    parser.add_argument("--out", type=Path, required=True, help="poses CSV to write")


def run(args: argparse.Namespace) -> int:
    from ..dataset.caches import ValidatorCache
    from ..localize.corrected import CorrectedPoses

    frames, roi, grid = open_dataset_run(args)
    source = open_map(args.map, map_format=args.map_format)
    poses = CorrectedPoses(source, ValidatorCache(grid, roi, args.occluders), grid, args.method, args.search_radius)
    skipped = 0
    results: list[LocalizationResult] = []
    bar = Progress(len(frames), label="localize")
    with AtomicOutput(args.out) as out, StopSignals() as stop:
        writer = PosesWriter(out.file)
        try:
            for frame in frames:
                if stop.received:
                    break
                try:
                    result = poses.result(frame)
                except MapvalError as exc:
                    skipped += 1
                    _warn(f"skipping {frame.name}: {exc}")
                    bar.update(note=f"{skipped} skipped")
                    continue
                writer.write(frame.name, result)
                results.append(result)
                bar.update()
        finally:
            bar.close()
        if stop.received:
            if results:
                out.commit()
            _warn(
                f"stopped by {stop.name}: "
                + (
                    f"{args.out} holds the {len(results)} frames localized of {len(frames)}, the rest are missing"
                    if results
                    else f"no frame localized, {args.out} not written"
                )
            )
            return stop.exit_code
        if not results:
            raise DatasetError(
                f"no frame of split {args.split!r} could be localized ({skipped} skipped); {args.out} not written"
            )
        out.commit()
    print(summary(args.out, results, skipped))
    return 0


def _warn(message: str) -> None:
    print(f"mapval localize: warning: {message}", file=sys.stderr)


def summary(path: Path, results: list[LocalizationResult], skipped: int) -> str:
    """One line: frames corrected, dice before/after as mean ± std (the paper's form), time per frame."""
    corrected = [r for r in results if r.corrected]
    text = f"{path}: {len(corrected)} of {len(results)} frames corrected, {skipped} skipped"
    if corrected:
        before = np.array([r.dice_before for r in corrected], dtype=float)
        after = np.array([r.dice_after for r in corrected], dtype=float)
        time_ms = 1e3 * np.median([r.time_s for r in results])
        text += (
            f"; dice {np.nanmean(before):.2f} ± {np.nanstd(before):.2f} before, "
            f"{np.nanmean(after):.2f} ± {np.nanstd(after):.2f} after; {time_ms:.0f} ms per frame (median)"
        )
    reasons = sorted({r.reason for r in results if not r.corrected})
    if reasons:
        text += "; not corrected: " + ", ".join(f"{sum(r.reason == k for r in results)} {k}" for k in reasons)
    return text
