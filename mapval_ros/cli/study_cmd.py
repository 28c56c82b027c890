"""``mapval study``: the paper's dataset study (Sec. IV) over Cityscapes-layout splits (:mod:`mapval_ros.study`)."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from ..dataset import CityscapesDataset, FrameRef, find_predictions
from ..errors import ConfigError, DatasetError
from ..memory import keep_freed_buffers
from ..validation.grid import BevGrid
from ..validation.labels import LABEL_ENCODINGS
from .command import add_command
from .dataset_args import (
    add_coverage_radius_option,
    add_dataset_options,
    add_edge_tolerance_option,
    add_search_options,
    checked_coverage_radius,
    checked_edge_tolerance,
    coverage_radius,
    edge_tolerance,
)

if TYPE_CHECKING:
    from ..study.threshold_sets import ThresholdChoice


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "study",
        run,
        help="the paper's dataset study: correction, metrics, thresholds for the node, precision/recall",
        description="Clean the frames (ground truth with the label ground), learn the camera's region of interest, "
        "correct every pose on its ground truth, validate ground truth and prediction there, set the node's "
        "alarm thresholds at a false-alarm rate of the ground truth (or by the paper's recipe, or apply "
        "another study's), report the frames the node would alarm on (fp/fn/fp+fn/dice), and score the "
        "identified error cells against the true ones. Writes report.md, frames.csv, summary.json, "
        "thresholds.yaml, roi.png and the figures to --out.",
    )
    add_dataset_options(parser, several_maps=True)
    parser.add_argument(
        "--predictions",
        type=Path,
        required=True,
        help="folder of predictions, Cityscapes results convention (<city>_<seq>_<frame>*.png)",
    )
    parser.add_argument(
        "--label-encoding",
        choices=LABEL_ENCODINGS,
        default="labelIds",
        help="encoding of the prediction PNGs (default labelIds)",
    )
    parser.add_argument(
        "--poses", type=Path, default=None, help="poses.csv of mapval localize: take these poses instead of correcting"
    )
    parser.add_argument(
        "--pose-sigma",
        type=float,
        default=None,
        metavar="M",
        help="with --poses: they are precise to M m (RTK, a localization stack): the map repair anchors each frame "
        "at its pose with this σ instead of at its vehicle JSON's GPS fix (default: GPS-anchored, σ from the fit)",
    )
    add_search_options(parser)
    add_edge_tolerance_option(
        parser,
        "default: the false-alarm-rate recipe's (docs/study.md), 0 with --thresholds-from paper (the paper's "
        "metrics), the file's with --thresholds",
    )
    add_coverage_radius_option(parser, "the file's with --thresholds")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write (created)")
    parser.add_argument(
        "--min-dice",
        type=float,
        default=None,
        help="keep frames whose ground-truth dice after correction is above this for the thresholds "
        "(default: the median)",
    )
    thresholds = parser.add_argument_group("thresholds", "how the node's alarm thresholds are set")
    thresholds.add_argument(
        "--false-alarm-rate",
        type=float,
        default=0.05,
        metavar="RATE",
        help="share of a perfect segmentation's new frames the error thresholds may alarm on, with 90%% confidence "
        "from the ground truth of all studied frames (on held-out repairs when the map is repaired), shared by IoS, "
        "IoM and dice (default 0.05); warn at twice that",
    )
    thresholds.add_argument(
        "--thresholds-from",
        choices=("false-alarm-rate", "paper"),
        default="false-alarm-rate",
        help="false-alarm-rate (default), or the paper's recipe: lower whisker and quartile of the frames whose "
        "ground truth fits above the median",
    )
    thresholds.add_argument(
        "--thresholds",
        type=Path,
        default=None,
        metavar="FILE",
        help="apply the thresholds.yaml of another study (its BEV grid, occluders, edge tolerance and ROI too) instead "
        "of deriving them: judge these frames by it",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="worker processes (default: the CPUs this process may use)",
    )
    parser.add_argument(
        "--executor",
        choices=("process", "dask"),
        default="process",
        help="process: a local process pool (default); dask: a Dask distributed cluster",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="with --executor dask: the scheduler to use (default: a local cluster of --workers)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out: frames already done there are not computed again",
    )
    parser.add_argument(
        "--examples",
        type=int,
        default=3,
        metavar="N",
        help="example panels of the N worst false-positive and N worst false-negative frames (default 3)",
    )
    parser.add_argument(
        "--no-repair",
        action="store_true",
        help="study the map as given: do not learn its errors from the ground truth (by default the frames are "
        "studied again on the repaired map, written to --out as repaired.osm with map_changes.csv)",
    )


def select_frames(root: Path, splits: list[str], cities: list[str] | None) -> list[FrameRef]:
    """The frames of the comma-separated splits (a city need be in one of them only)."""
    dataset = CityscapesDataset(root)
    if cities is not None:
        known = {c for s in splits for c in dataset.cities(s)}
        missing = [c for c in cities if c not in known]
        if missing:
            raise DatasetError(f"city {', '.join(missing)} in none of the splits {', '.join(splits)} of {root}")
    frames: list[FrameRef] = []
    for split in splits:
        wanted = None if cities is None else [c for c in cities if c in dataset.cities(split)]
        if wanted != []:
            frames += dataset.frames(split, wanted)
    return frames


def run(args: argparse.Namespace) -> int:
    try:
        from ..study.run import StudyOptions, run_study
    except ImportError as exc:  # matplotlib, from the study extra
        raise ConfigError(f"mapval study needs the study extra (pip install 'mapval_ros[study]'): {exc}") from None
    from ..study.config import StudyConfig

    _check_options(args)
    keep_freed_buffers()  # a frame's arrays and the map repair's reuse freed pages: mapval_ros/memory.py
    choice, applied = _threshold_choice(args)
    splits = [s.strip() for s in args.split.split(",") if s.strip()]
    frames = select_frames(args.dataset, splits, args.city)
    if not frames:
        raise DatasetError(f"no frames in split {args.split!r} of {args.dataset}")
    predictions = find_predictions(args.predictions)
    grid = BevGrid.parse(args.bev) if args.bev is not None else BevGrid()
    if applied is not None:
        grid, roi, occluders, tolerance, coverage = _applied_calibration(args, grid, applied)
    else:
        from ..study.threshold_sets import EDGE_TOLERANCE

        roi, occluders = args.roi, args.occluders
        tolerance = edge_tolerance(args.edge_tolerance, EDGE_TOLERANCE[args.thresholds_from])
        coverage = coverage_radius(args.coverage_radius)
    config = StudyConfig(
        args.dataset,
        args.predictions,
        tuple(args.map),
        args.map_format,
        args.label_encoding,
        args.poses,
        args.method,
        args.search_radius,
        roi,
        grid,
        occluders,
        tolerance,
        coverage,
        args.pose_sigma,
    )
    options = StudyOptions(
        args.executor,
        args.workers,
        args.scheduler,
        args.resume,
        args.min_dice,
        args.examples,
        choice,
        not args.no_repair,
    )
    inputs = _inputs(args, grid, occluders, tolerance, coverage)
    end = run_study(config, frames, predictions, args.out, options, inputs)
    if end.summary is not None:
        print(end.summary)
    return end.exit_code


def _check_options(args: argparse.Namespace) -> None:
    """Refuse options no study can run with before any frame is read (ConfigError)."""
    from ..localize.corrected import MAX_RADIUS_M
    from ..localize.poses import written_by_localize

    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out {args.out} exists and is not a folder")
    if not args.out.parent.is_dir():
        raise ConfigError(f"--out {args.out}: directory {args.out.parent} does not exist")
    if args.min_dice is not None and not (0.0 <= args.min_dice < 1.0):
        raise ConfigError(f"--min-dice must be in [0, 1), got {args.min_dice}")
    if args.poses is None and not (0.0 < args.search_radius <= MAX_RADIUS_M and math.isfinite(args.search_radius)):
        raise ConfigError(f"--search-radius must be in (0, {MAX_RADIUS_M:g}] m, got {args.search_radius}")
    if args.pose_sigma is not None and args.poses is None:
        raise ConfigError("--pose-sigma says how precise the poses of --poses are: give --poses too")
    if args.pose_sigma is not None and not (0.0 < args.pose_sigma < math.inf):
        raise ConfigError(f"--pose-sigma must be a positive number of metres, got {args.pose_sigma}")
    if args.pose_sigma is not None and written_by_localize(args.poses):
        raise ConfigError(
            f"--poses {args.poses} is mapval localize's, corrected on the map (so they take up its offsets, and an "
            "uncorrected frame keeps its GPS fix): no precise poses to anchor the repair at; leave out --pose-sigma, "
            "or give poses of RTK or a localization stack (columns frame,lat,lon,heading_deg)"
        )
    if args.examples < 0:
        raise ConfigError(f"--examples must be at least 0, got {args.examples}")
    if not (0.0 < args.false_alarm_rate < 1.0):
        raise ConfigError(f"--false-alarm-rate must be in (0, 1), got {args.false_alarm_rate}")


def _inputs(args: argparse.Namespace, grid: BevGrid, occluders: str, tolerance: float, coverage: float) -> dict:
    """What the study was run on and with, for summary.json and the head of report.md."""
    return {
        "dataset": str(args.dataset),
        "split": args.split,
        "cities": args.city,
        "maps": [str(m) for m in args.map],
        "predictions": str(args.predictions),
        "poses": str(args.poses) if args.poses is not None else f"the correction ({args.method})",
        "pose_sigma": args.pose_sigma,
        "label_encoding": args.label_encoding,
        "occluders": occluders,
        "edge_tolerance": tolerance,
        "coverage_radius": coverage,
        "thresholds": str(args.thresholds) if args.thresholds is not None else args.thresholds_from,
        "false_alarm_rate": args.false_alarm_rate,
        "bev": [grid.x_min, grid.x_max, grid.half_width, grid.cell],
        "min_dice": args.min_dice,
    }


def _threshold_choice(args: argparse.Namespace) -> tuple[ThresholdChoice, dict | None]:
    """How the thresholds are set, and with --thresholds the node parameters of that file."""
    from ..study.threshold_sets import FILE, ThresholdChoice, read_thresholds

    if args.thresholds is None:
        return ThresholdChoice(args.thresholds_from, args.false_alarm_rate), None
    sets, params = read_thresholds(args.thresholds)
    return ThresholdChoice(FILE, args.false_alarm_rate, sets, str(args.thresholds)), params


def _applied_calibration(
    args: argparse.Namespace, grid: BevGrid, params: dict
) -> tuple[BevGrid, Path | None, str, float, float]:
    """The BEV grid, ROI, occluders, map-edge tolerance and coverage radius of an applied thresholds.yaml: the
    thresholds hold for them only, so options that say otherwise are refused (a file without a tolerance was
    calibrated without one; one without a coverage radius is run by the node at its default)."""
    from ..map.coverage import COVERAGE_RADIUS_M

    try:
        b = params["bev"]
        applied_grid = BevGrid(float(b["x_min"]), float(b["x_max"]), float(b["half_width"]), float(b["cell"]))
        occluders = str(params["occluders"])
        mask = params.get("roi", {}).get("mask_file") or None
        tolerance = float(params.get("edge_tolerance", 0.0))
        coverage = float(params.get("coverage_radius_m", COVERAGE_RADIUS_M))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"--thresholds {args.thresholds}: no BEV grid and occluders in it ({exc})") from None
    checked_edge_tolerance(tolerance, f"--thresholds {args.thresholds}: edge_tolerance")
    checked_coverage_radius(coverage, f"--thresholds {args.thresholds}: coverage_radius_m")
    roi = None if mask is None else (args.thresholds.parent / mask)
    if args.bev is not None and grid != applied_grid:
        raise ConfigError(f"--bev {args.bev} differs from the grid of --thresholds {args.thresholds}")
    if args.occluders != occluders and args.occluders != "ground":
        raise ConfigError(f"--occluders {args.occluders} differs from {occluders} of --thresholds {args.thresholds}")
    if args.roi is not None and (roi is None or args.roi.resolve() != roi.resolve()):
        raise ConfigError(f"--roi {args.roi} differs from the ROI of --thresholds {args.thresholds}")
    if args.edge_tolerance is not None and edge_tolerance(args.edge_tolerance, tolerance) != tolerance:
        raise ConfigError(
            f"--edge-tolerance {args.edge_tolerance:g} differs from {tolerance:g} m of --thresholds {args.thresholds}"
        )
    if args.coverage_radius is not None and coverage_radius(args.coverage_radius) != coverage:
        raise ConfigError(
            f"--coverage-radius {args.coverage_radius:g} differs from {coverage:g} m of --thresholds {args.thresholds}"
        )
    return applied_grid, roi, occluders, tolerance, coverage
