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

import numpy as np

from ..dataset import FrameRef
from ..dataset.caches import ValidatorCache
from ..errors import MapvalError
from ..localize import LocalizationResult
from ..localize.corrected import CorrectedPoses
from ..localize.poses import PosesWriter
from ..map import open_map
from . import loop_report
from .command import add_command
from .dataset_args import add_dataset_options, add_search_options, open_dataset_run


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
    from ..dataset.frame_loop import FrameLoop

    frames, roi, grid = open_dataset_run(args)
    source = open_map(args.map, map_format=args.map_format)
    poses = CorrectedPoses(source, ValidatorCache(grid, roi, args.occluders), grid, args.method, args.search_radius)
    results: list[LocalizationResult] = []

    def skip(frame: FrameRef, exc: MapvalError) -> None:
        _warn(f"skipping {frame.name}: {exc}")

    with FrameLoop([args.out], label="localize") as loop:
        writer = PosesWriter(loop.files[0])
        for frame, result in loop.run(frames, poses.result, skip):
            writer.write(frame.name, result)
            results.append(result)
    summary = loop.summary
    stopped = loop_report.conclude(summary, "localized", f"split {args.split!r}", _warn)
    if stopped is not None:
        return stopped
    print(summary_line(args.out, results, summary.n_skipped))
    return 0


def _warn(message: str) -> None:
    print(f"mapval localize: warning: {message}", file=sys.stderr)


def summary_line(path: Path, results: list[LocalizationResult], skipped: int) -> str:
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
