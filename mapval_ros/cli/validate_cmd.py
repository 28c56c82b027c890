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
from collections import Counter
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..dataset import find_predictions
from ..dataset.atomic_output import AtomicOutput, StopSignals
from ..errors import ConfigError, DatasetError, MapvalError
from ..localize.poses import COLUMNS as POSES_COLUMNS
from ..localize.poses import REQUIRED, PoseFile, format_number, result_row
from ..map import open_map
from ..progress import Progress
from ..validation.labels import LABEL_ENCODINGS
from .command import add_command
from .dataset_args import add_dataset_options, add_search_options, open_dataset_run

if TYPE_CHECKING:  # the rest is imported where it is used: ``--help`` needs none of it (OpenCV, shapely, ...)
    from ..dataset import FrameRef, PoseSource
    from ..dataset.caches import MapExtent, TileCache, ValidatorCache
    from ..localize.corrected import CorrectedPoses
    from ..map.source import RoadSource
    from ..validation.attribution import Attribution
    from ..validation.grid import BevGrid

COLUMNS = (
    "frame",
    "split",
    "city",
    "lat",
    "lon",
    "heading_deg",
    "ios",
    "iom",
    "dice",
    "tp_area_m2",
    "fp_area_m2",
    "fn_area_m2",
    "map_area_m2",
    "occluded_map_area_m2",
    "visible_area_m2",
    "note",
)
#: With ``--correct``: the columns of ``poses.csv`` after frame and pose.
CORRECTION_COLUMNS = POSES_COLUMNS[len(REQUIRED) :]
#: ``--attribution``: one row per frame and road with errors; way_id and highway are empty for FP off the map.
ATTRIBUTION_COLUMNS = ("frame", "way_id", "name", "highway", "fp_m2", "fn_m2")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "validate",
        run,
        help="validate a Cityscapes-layout split (ground truth or predictions) against the map",
        description="One CSV row per frame: IoS, IoM, dice, FP/FN/visible areas at the pose in the frame's vehicle "
        "JSON. Without --predictions the ground truth (gtFine labelIds) is validated.",
    )
    add_dataset_options(parser)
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


def run(args: argparse.Namespace) -> int:
    if args.predictions is None and args.label_encoding != "labelIds":
        raise ConfigError("--label-encoding applies to --predictions; the ground truth is read as labelIds")
    from ..dataset.caches import MapExtent, TileCache, ValidatorCache

    frames, roi, grid = open_dataset_run(args)
    predictions = find_predictions(args.predictions) if args.predictions is not None else None
    source = open_map(args.map, map_format=args.map_format)
    if args.overlays is not None:
        args.overlays.mkdir(parents=True, exist_ok=True)

    tiles = TileCache(source, reach_m=grid.reach_m + 5.0)
    extent = MapExtent(source.bbox, tiles.reach_m)
    validators = ValidatorCache(grid, roi, args.occluders)
    poses = _pose_source(args, source, grid, validators)
    columns = COLUMNS + (CORRECTION_COLUMNS if args.correct else ())
    skipped: Counter[str] = Counter()
    done = 0
    dice: list[float] = []
    bar = Progress(len(frames), label="validate")
    with ExitStack() as stack:
        outputs = [stack.enter_context(AtomicOutput(path)) for path in (args.out, args.attribution) if path]
        stop = stack.enter_context(StopSignals())
        writer = csv.writer(outputs[0].file)
        writer.writerow(columns)
        road_writer = csv.writer(outputs[1].file) if args.attribution else None
        if road_writer:
            road_writer.writerow(ATTRIBUTION_COLUMNS)
        try:
            for frame in frames:
                if stop.received:
                    break
                try:
                    row, roads = _validate_frame(frame, args, predictions, poses, tiles, validators, extent)
                except MapvalError as exc:
                    reason = type(exc).__name__
                    skipped[reason] += 1
                    _warn(f"skipping {frame.name}: {exc}")
                    bar.update(note=f"{sum(skipped.values())} skipped")
                    continue
                writer.writerow(row)
                if road_writer:
                    road_writer.writerows(roads)
                done += 1
                dice.append(float(row[COLUMNS.index("dice")]))
                bar.update()
        finally:
            bar.close()
        written = " and ".join(str(out.path) for out in outputs)
        if stop.received:
            for out in outputs if done else ():
                out.commit()
            hold = "holds" if len(outputs) == 1 else "hold"
            _warn(
                f"stopped by {stop.name}: "
                + (
                    f"{written} {hold} the {done} frames validated of {len(frames)}, the rest are missing"
                    if done
                    else f"no frame validated, {written} not written"
                )
            )
            return stop.exit_code
        n_skip = sum(skipped.values())
        reasons = ", ".join(f"{n} {k}" for k, n in sorted(skipped.items()))
        if done == 0:
            raise DatasetError(
                f"no frame of split {args.split!r} could be validated ({n_skip} skipped: {reasons}); "
                f"{written} not written"
            )
        if n_skip:
            _warn(f"skipped {n_skip} of {len(frames)} frames ({reasons})")
        for out in outputs:
            out.commit()
    if predictions is not None:
        names = {f.name for f in frames}
        unmatched = sum(1 for name in predictions if name not in names)
        if unmatched:
            _warn(f"{unmatched} prediction(s) in {args.predictions} match no frame of the selection")
    finite = np.array([d for d in dice if math.isfinite(d)])
    median = f"{np.median(finite):.3f}" if len(finite) else "n/a"
    print(
        f"{args.out}: {done} frames validated, {n_skip} skipped; dice median {median}; "
        f"{tiles.loads} map tile(s), {len(validators)} calibration(s)"
    )
    return 0


def _pose_source(args: argparse.Namespace, source: RoadSource, grid: BevGrid, validators: ValidatorCache) -> PoseSource:
    """Where frame poses come from: the vehicle JSON, a poses file (``--poses``) or the correction (``--correct``)."""
    from ..dataset import VehiclePoses
    from ..localize.corrected import CorrectedPoses

    if args.poses is not None:
        return PoseFile(args.poses)
    if args.correct:
        return CorrectedPoses(source, validators, grid, args.method, args.search_radius)
    return VehiclePoses()


def _validate_frame(
    frame: FrameRef,
    args: argparse.Namespace,
    predictions: dict[str, Path] | None,
    poses: PoseSource,
    tiles: TileCache,
    validators: ValidatorCache,
    extent: MapExtent,
) -> tuple[list[str], list[list[str]]]:
    """One frame's CSV row and its ``--attribution`` rows; raises a MapvalError for anything that makes the frame
    unusable.

    The vehicle JSON is checked by the pose source that reads it (not at all with ``--poses``).
    """
    import cv2

    from ..dataset import check_frame, read_image, read_label_png
    from ..localize.corrected import CorrectedPoses

    if predictions is not None:
        label_path = predictions.get(frame.name)
        if label_path is None:
            raise DatasetError(f"no prediction for {frame.name} in {args.predictions}")
        camera = check_frame(frame, label_path, ground_truth=False, vehicle=False).camera
        labels = read_label_png(label_path, args.label_encoding)
    else:
        if frame.label_ids is None:
            raise DatasetError(f"no gtFine labelIds for {frame.name}")
        camera = check_frame(frame, vehicle=False).camera
        labels = read_label_png(frame.label_ids, "labelIds")
    pose = poses.pose(frame)
    extent.check(frame.name, pose)
    height, width = labels.shape
    validator = validators.get(camera, (width, height))
    tile = tiles.around(pose)
    want_overlays = args.overlays is not None
    rgb = None
    if want_overlays and frame.image is not None:
        try:
            rgb = read_image(frame.image)
        except DatasetError as exc:
            _warn(f"{frame.name}: camera overlay over the segmentation: {exc}")
        if rgb is not None and rgb.shape[:2] != labels.shape:
            rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    result = validator.validate(
        labels,
        tile,
        pose,
        overlay=want_overlays,
        camera_overlay=want_overlays,
        rgb=rgb,
        attribution=want_overlays or args.attribution is not None,
    )
    if want_overlays:
        for suffix, image in (("bev", result.bev_overlay), ("camera", result.camera_overlay)):
            if image is None:  # validate draws each overlay it is asked for
                raise RuntimeError(f"{frame.name}: validated without its {suffix} overlay")
            path = args.overlays / f"{frame.name}_{suffix}.png"
            if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
                raise ConfigError(f"cannot write overlay {path}")
    m = result.metrics
    row = [
        frame.name,
        frame.split,
        frame.city,
        f"{pose.lat:.8f}",
        f"{pose.lon:.8f}",
        f"{pose.heading_deg:.4f}",
        format_number(m.ios, 6),
        format_number(m.iom, 6),
        format_number(m.dice, 6),
        f"{m.tp_area_m2:.3f}",
        f"{m.fp_area_m2:.3f}",
        f"{m.fn_area_m2:.3f}",
        f"{m.map_cells * m.cell_area:.3f}",
        f"{m.occluded_map_cells * m.cell_area:.3f}",
        f"{m.visible_area_m2:.3f}",
        m.note,
    ] + (_correction_row(frame, poses) if isinstance(poses, CorrectedPoses) else [])  # with --correct
    roads = result.attribution  # there when --attribution asked for it (and with --overlays, which names roads)
    return row, _road_rows(frame.name, roads) if args.attribution and roads is not None else []


def _road_rows(name: str, attribution: Attribution) -> list[list[str]]:
    """The ``--attribution`` rows of a frame, most error first; FP off the map has no way id and no class."""
    return [
        [
            name,
            "" if r.off_map else str(r.way_id),
            r.label if r.off_map else r.name,
            r.highway,
            f"{r.fp_m2:.3f}",
            f"{r.fn_m2:.3f}",
        ]
        for r in attribution.roads
    ]


def _correction_row(frame: FrameRef, poses: CorrectedPoses) -> list[str]:
    """The ``--correct`` columns: ``poses.csv``'s after its pose (which the row already has)."""
    return result_row(frame.name, poses.result(frame))[len(REQUIRED) :]
