"""``mapval validate``: score every frame of a Cityscapes-layout split against the street map, one CSV row each.

The labels are the ground truth (``gtFine/*_gtFine_labelIds.png``) or, with
``--predictions``, a results-convention folder. The pose of a frame comes from its
vehicle JSON. The map is opened once; a tile is cut around the first frame and
reused while it covers the next frame's view; one :class:`FrameValidator` is built
per distinct calibration and image size. With ``--attribution`` a second CSV names
the map roads each frame's errors are on, one row per road (and one for
false positives off the map). A frame whose files are missing or
unreadable, or whose files say impossible things (:func:`~mapval_ros.dataset.check_frame`,
a position outside the map), is skipped with a warning, and the skips are
counted at the end; a fatal problem (no dataset, no map, an unwritable output)
is one line and exit 2. The CSV appears complete or not at all
(:class:`~mapval_ros.dataset.atomic_output.AtomicOutput`); SIGINT or SIGTERM stop after
the frame in progress and keep the frames done, saying so.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, DatasetError, MapvalError
from ..localize.poses import COLUMNS as POSES_COLUMNS
from ..localize.poses import REQUIRED, PoseFile, result_row
from ..map import open_map
from ..validation.labels import LABEL_ENCODINGS
from . import loop_report
from .command import add_command
from .dataset_args import (
    add_coverage_radius_option,
    add_dataset_options,
    add_edge_tolerance_option,
    add_search_options,
    coverage_radius,
    edge_tolerance,
    open_dataset_run,
)
from .validate_bag_cmd import add_bag_options
from .validate_bag_cmd import run as run_bag
from .validate_rows import ATTRIBUTION_COLUMNS, COLUMNS, MetricsRow, RoadRow, cells

if TYPE_CHECKING:  # the rest is imported where it is used: ``--help`` needs none of it (OpenCV, shapely, ...)
    from ..dataset import FrameRef, PoseSource
    from ..dataset.caches import MapExtent, ValidatorCache
    from ..map.source import RoadSource
    from ..map.tile_cache import TileCache
    from ..validation.bev import BevGrid
    from ..validation.camera import CameraModel
    from ..validation.validator import ValidationResult

#: With ``--correct``: the columns of ``poses.csv`` after frame and pose.
CORRECTION_COLUMNS = POSES_COLUMNS[len(REQUIRED) :]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "validate",
        run,
        help="validate a Cityscapes-layout split (ground truth or predictions), or recorded bags, against the map",
        description="One CSV row per frame: IoS, IoM, dice, FP/FN/visible areas at the pose in the frame's vehicle "
        "JSON. Without --predictions the ground truth (gtFine labelIds) is validated. With --bag instead of "
        "--dataset: each frame of recorded bags through the validator node's runtime, with its status and alarms.",
    )
    add_dataset_options(parser, required=False)
    add_bag_options(parser)
    parser.add_argument(
        "--predictions",
        type=Path,
        default=None,
        help="folder of predictions, Cityscapes results convention (<city>_<seq>_<frame>*.png)",
    )
    parser.add_argument(
        "--label-encoding",
        choices=LABEL_ENCODINGS,
        default="labelIds",
        help="encoding of the prediction PNGs (default labelIds; ground truth is always labelIds)",
    )
    add_edge_tolerance_option(parser, "default 0: the paper's metrics")
    add_coverage_radius_option(parser, "the reason is in the row's note")
    parser.add_argument("--out", type=Path, required=True, help="metrics CSV to write")
    parser.add_argument(
        "--attribution",
        type=Path,
        default=None,
        metavar="ROADS_CSV",
        help="also write the map roads each frame's errors are on: frame, way_id, name, highway, "
        "fp_m2, fn_m2 (FN on the road they lie on, FP on the nearest road within 4 m, else "
        "a row named off-map)",
    )
    parser.add_argument(
        "--overlays",
        type=Path,
        default=None,
        help="folder for per-frame overlays (<frame>_bev.png, <frame>_camera.png)",
    )
    pose_source = parser.add_mutually_exclusive_group()
    pose_source.add_argument(
        "--poses",
        type=Path,
        default=None,
        help="poses.csv of mapval localize: validate at these poses, not the vehicle JSON's",
    )
    pose_source.add_argument(
        "--correct",
        action="store_true",
        help="correct each pose against the frame's ground truth first (as mapval localize) "
        "and add the correction's columns",
    )
    add_search_options(parser)


def _warn(message: str) -> None:
    print(f"mapval validate: warning: {message}", file=sys.stderr)


@dataclass(frozen=True)
class ValidateOptions:
    """What ``mapval validate`` was asked for, read off the command line once (the dataset options apart)."""

    out: Path
    #: A results-convention folder, or None to validate the ground truth.
    predictions: Path | None
    label_encoding: str
    attribution: Path | None
    overlays: Path | None
    #: Where poses come from: a ``poses.csv`` (``--poses``), the correction (``correct``), else the vehicle JSON.
    poses: Path | None
    correct: bool
    method: str
    search_radius: float
    #: A frame whose pose before correction has no map road within this (m) is not judged (the node's parameter).
    coverage_radius: float

    @classmethod
    def of(cls, args: argparse.Namespace) -> ValidateOptions:
        if args.predictions is None and args.label_encoding != "labelIds":
            raise ConfigError("--label-encoding applies to --predictions; the ground truth is read as labelIds")
        return cls(
            args.out,
            args.predictions,
            args.label_encoding,
            args.attribution,
            args.overlays,
            args.poses,
            args.correct,
            args.method,
            args.search_radius,
            coverage_radius(args.coverage_radius),
        )

    @property
    def outputs(self) -> list[Path]:
        """The CSVs to write: the metrics, and the roads with ``--attribution``."""
        return [self.out] + ([self.attribution] if self.attribution is not None else [])


@dataclass(frozen=True)
class _Validated:
    """One frame's rows: its metrics, the ``--correct`` columns (text from ``poses.csv``'s writer), its roads; and
    whether it is judged (:func:`~mapval_ros.map.coverage.no_road_near`; the reason is in the row's note)."""

    row: MetricsRow
    correction: list[str]
    roads: list[RoadRow]
    judged: bool


def run(args: argparse.Namespace) -> int:
    if args.bag:
        return run_bag(args)
    if args.dataset is None or args.split is None:
        raise ConfigError("give --dataset ROOT --split SPLIT, or --bag PATH")
    from ..dataset import find_predictions
    from ..dataset.caches import MapExtent, ValidatorCache
    from ..dataset.frame_loop import FrameLoop
    from ..map.tile_cache import REACH_MARGIN_M, TileCache

    options = ValidateOptions.of(args)
    frames, roi, grid = open_dataset_run(args)
    predictions = find_predictions(options.predictions) if options.predictions is not None else None
    source = open_map(args.map, map_format=args.map_format)
    if options.overlays is not None:
        options.overlays.mkdir(parents=True, exist_ok=True)

    tiles = TileCache(source, reach_m=max(grid.reach_m, options.coverage_radius) + REACH_MARGIN_M)
    extent = MapExtent(source.bbox, tiles.reach_m)
    validators = ValidatorCache(grid, roi, args.occluders, edge_tolerance(args.edge_tolerance, 0.0))
    poses = _pose_source(options, source, grid, validators)
    dice: list[float] = []  # of the frames judged
    not_judged = 0

    def validate(frame: FrameRef) -> _Validated:
        return _validate_frame(frame, options, predictions, poses, tiles, validators, extent)

    def skip(frame: FrameRef, exc: MapvalError) -> None:
        _warn(f"skipping {frame.name}: {exc}")

    with FrameLoop(options.outputs, label="validate") as loop:
        writer = csv.writer(loop.files[0])
        writer.writerow(COLUMNS + (CORRECTION_COLUMNS if options.correct else ()))
        road_writer = csv.writer(loop.files[1]) if options.attribution is not None else None
        if road_writer:
            road_writer.writerow(ATTRIBUTION_COLUMNS)
        for _, validated in loop.run(frames, validate, skip):
            writer.writerow(cells(validated.row) + validated.correction)
            if road_writer:
                road_writer.writerows(cells(road) for road in validated.roads)
            if validated.judged:
                dice.append(validated.row.dice)
            not_judged += not validated.judged
    summary = loop.summary
    stopped = loop_report.conclude(summary, "validated", f"split {args.split!r}", _warn)
    if stopped is not None:
        return stopped
    if predictions is not None:
        names = {f.name for f in frames}
        unmatched = sum(1 for name in predictions if name not in names)
        if unmatched:
            _warn(f"{unmatched} prediction(s) in {options.predictions} match no frame of the selection")
    finite = np.array([d for d in dice if math.isfinite(d)])
    median = f"{np.median(finite):.3f}" if len(finite) else "n/a"
    print(
        f"{options.out}: {summary.done} frames validated, {summary.n_skipped} skipped, {not_judged} not judged "
        f"(no map road within {options.coverage_radius:g} m); dice median {median}; "
        f"{tiles.loads} map tile(s), {len(validators)} calibration(s)"
    )
    return 0


def _pose_source(options: ValidateOptions, source: RoadSource, grid: BevGrid, validators: ValidatorCache) -> PoseSource:
    """Where frame poses come from: the vehicle JSON, a poses file (``--poses``) or the correction (``--correct``)."""
    from ..dataset import VehiclePoses
    from ..localize.corrected import CorrectedPoses

    if options.poses is not None:
        return PoseFile(options.poses)
    if options.correct:
        return CorrectedPoses(source, validators, grid, options.method, options.search_radius)
    return VehiclePoses()


def _validate_frame(
    frame: FrameRef,
    options: ValidateOptions,
    predictions: dict[str, Path] | None,
    poses: PoseSource,
    tiles: TileCache,
    validators: ValidatorCache,
    extent: MapExtent,
) -> _Validated:
    """One frame's rows; raises a MapvalError for anything that makes the frame unusable.

    The vehicle JSON is checked by the pose source that reads it (not at all with ``--poses``).
    """
    from ..localize.corrected import CorrectedPoses
    from ..map.coverage import no_road_near

    labels, camera = _labels(frame, options, predictions)
    pose = poses.pose(frame)
    extent.check(frame.name, pose)
    height, width = labels.shape
    validator = validators.get(camera, (width, height))
    tile = tiles.around(pose)
    overlays = options.overlays
    result = validator.validate(
        labels,
        tile,
        pose,
        overlay=overlays is not None,
        camera_overlay=overlays is not None,
        rgb=_camera_image(frame, labels.shape) if overlays is not None else None,
        attribution=overlays is not None or options.attribution is not None,
    )
    if overlays is not None:
        _write_overlays(frame.name, result, overlays)
    row = MetricsRow.of(frame.name, frame.split, frame.city, pose, result.metrics)
    # With --correct, poses.csv's columns after its pose (which the row already has).
    corrected = poses.result(frame) if isinstance(poses, CorrectedPoses) else None
    correction = result_row(frame.name, corrected)[len(REQUIRED) :] if corrected is not None else []
    before = corrected.gps if corrected is not None else pose  # the pose before any correction, as the node's fix
    reason = no_road_near(tiles.around(before), before.lat, before.lon, options.coverage_radius)
    if reason:
        row = replace(row, note="; ".join(n for n in (reason, row.note) if n))
    # The roads are there when --attribution asked for them (and with --overlays, which names roads).
    roads = result.attribution.roads if options.attribution is not None and result.attribution is not None else ()
    return _Validated(row, correction, [RoadRow.of(frame.name, road) for road in roads], not reason)


def _labels(
    frame: FrameRef, options: ValidateOptions, predictions: dict[str, Path] | None
) -> tuple[np.ndarray, CameraModel]:
    """The frame's label image to validate (its prediction, or its ground truth) and its checked camera."""
    from ..dataset import check_frame, read_label_png

    if predictions is not None:
        label_path = predictions.get(frame.name)
        if label_path is None:
            raise DatasetError(f"no prediction for {frame.name} in {options.predictions}")
        camera = check_frame(frame, label_path, ground_truth=False, vehicle=False).camera
        return read_label_png(label_path, options.label_encoding), camera
    if frame.label_ids is None:
        raise DatasetError(f"no gtFine labelIds for {frame.name}")
    camera = check_frame(frame, vehicle=False).camera
    return read_label_png(frame.label_ids, "labelIds"), camera


def _camera_image(frame: FrameRef, shape: tuple[int, ...]) -> np.ndarray | None:
    """The camera image under the camera overlay, at the labels' size; None (with a warning) when unreadable."""
    import cv2

    from ..dataset import read_image

    if frame.image is None:
        return None
    try:
        rgb = read_image(frame.image)
    except DatasetError as exc:
        _warn(f"{frame.name}: camera overlay over the segmentation: {exc}")
        return None
    if rgb.shape[:2] != shape:
        rgb = cv2.resize(rgb, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    return rgb


def _write_overlays(name: str, result: ValidationResult, folder: Path) -> None:
    """``<frame>_bev.png`` and ``<frame>_camera.png`` in ``folder``."""
    import cv2

    for suffix, image in (("bev", result.bev_overlay), ("camera", result.camera_overlay)):
        if image is None:  # validate draws each overlay it is asked for
            raise RuntimeError(f"{name}: validated without its {suffix} overlay")
        path = folder / f"{name}_{suffix}.png"
        if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise ConfigError(f"cannot write overlay {path}")
