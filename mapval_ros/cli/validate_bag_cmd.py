"""``mapval validate --bag``: recorded bags through the node's runtime, offline, one CSV row per frame.

``mapval validate`` dispatches here when ``--bag`` is given. Every segmentation frame
of each bag gets the node's answer (:mod:`mapval_ros.bag.offline`): validate's columns,
and the bag, the frame's index and stamp, the node's status level and message, its
debounced alarm level and the alarms raised and cleared at that frame. The node's
topics and parameters apply: ``--topic KEY=NAME``, ``--params-file`` (a converted bag's
own ``mapval_params.yaml`` is read first). A bag read only in part (cut short, damaged
chunks, no metadata.yaml) is said in one line and makes the exit status 3; SIGINT or
SIGTERM stop after the frame in progress, keeping the frames done.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import math
import os
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError
from . import worded

if TYPE_CHECKING:
    from ..bag.offline import FrameRow
    from ..bag.validate_bags import BagJob

#: Exit status when every bag was validated but some could be read only in part (or not at all).
EXIT_INCOMPLETE = 3
#: What the bag CSV adds to ``mapval validate``'s columns: before them which frame of which bag, after them the
#: node's status and alarms.
LEADING = ("bag", "index", "stamp")
TRAILING = ("level", "message", "alarm_level", "alarms_raised", "alarms_cleared")
#: validate's options that are the node's parameters with --bag, and those that do not apply to a bag at all.
_AS_PARAMETER = {
    "bev": "bev.*",
    "roi": "roi.mask_file",
    "occluders": "occluders",
    "edge_tolerance": "edge_tolerance",
    "coverage_radius": "coverage_radius_m",
    "label_encoding": "label_encoding",
}
_DATASET_ONLY = ("split", "city", "predictions", "attribution", "poses", "correct")
_CITYSCAPES_NAME = re.compile(r"^(?P<city>.+)_\d{6}_\d{6}$")


def add_bag_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bag",
        type=Path,
        action="append",
        default=None,
        metavar="PATH",
        help="validate a recorded bag instead of a dataset: a rosbag2 folder (MCAP or SQLite3), a .mcap, .db3 or "
        "ROS 1 .bag file, or a folder of bags; repeat for several",
    )
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="KEY=NAME",
        help="with --bag: the topic of an input (keys segmentation, camera_info, fix, heading, image, frame_name; "
        "defaults: mapval convert's topics, segmentation=/segmentation/prediction)",
    )
    parser.add_argument(
        "--params-file",
        type=Path,
        action="append",
        default=[],
        help="with --bag: the node's parameters file (e.g. a study's thresholds.yaml); repeat, later ones win",
    )
    parser.add_argument("--timeline", type=Path, default=None, metavar="PNG", help="with --bag: metrics over bag time")
    parser.add_argument(
        "--workers", type=int, default=0, help="with --bag: bags validated at once (default: one per core)"
    )


def _check_options(args: argparse.Namespace) -> None:
    for name in _DATASET_ONLY:
        if getattr(args, name) not in (None, False):
            raise ConfigError(f"--{name.replace('_', '-')} applies to --dataset, not to --bag")
    defaults = {"occluders": "ground", "label_encoding": "labelIds"}
    for name, parameter in _AS_PARAMETER.items():
        if getattr(args, name) not in (None, defaults.get(name)):
            raise ConfigError(
                f"with --bag, --{name.replace('_', '-')} is the node's {parameter}: set it in --params-file"
            )
    if args.dataset is not None:
        raise ConfigError("give --dataset or --bag, not both")
    if args.workers < 0:
        raise ConfigError(f"--workers must be at least 0, got {args.workers}")
    if not args.out.parent.is_dir():
        raise ConfigError(f"--out {args.out}: directory {args.out.parent} does not exist")
    if args.timeline is not None and importlib.util.find_spec("matplotlib") is None:
        raise ConfigError("--timeline draws with matplotlib, which is not installed (pip install 'mapval_ros[study]')")


def _topic_overrides(items: list[str]) -> dict[str, str]:
    overrides = {}
    for item in items:
        key, sep, name = item.partition("=")
        if not sep or not key or not name.startswith("/"):
            raise ConfigError(f"--topic {item!r}: expected KEY=/absolute/name")
        overrides[key] = name
    return overrides


def _jobs(args: argparse.Namespace, bags: list[Path]) -> list[BagJob]:
    from ..bag.frames import PARAMS_FILE
    from ..bag.offline import bag_topics
    from ..bag.validate_bags import BagJob
    from ..runtime.params_file import settings_from_files

    topics = bag_topics(_topic_overrides(args.topic))
    overrides = {"map_file": str(args.map), "map_format": args.map_format}
    jobs = []
    for bag in bags:
        own = [bag / PARAMS_FILE] if bag.is_dir() and (bag / PARAMS_FILE).is_file() else []
        settings = settings_from_files(own + args.params_file, overrides)
        jobs.append(BagJob(bag, settings, args.map, args.map_format, topics, args.overlays))
    return jobs


def _cells(row: FrameRow) -> list[str]:
    """A frame's CSV text: which frame of which bag, validate's columns (empty where it was not validated), the
    node's status and alarms."""
    from .validate_rows import COLUMNS, MetricsRow, cells

    named = _CITYSCAPES_NAME.match(row.name)
    city = named["city"] if named else ""
    if row.metrics is None or row.pose is None:
        middle = [row.name, "", city] + [""] * 3 + ["nan"] * 3 + [""] * (len(COLUMNS) - 9)
    else:
        middle = cells(MetricsRow.of(row.name, "", city, row.pose, row.metrics))
    alarms = [row.alarm_level.name, "; ".join(row.raised), "; ".join(row.cleared)]
    return [row.bag, str(row.index), row.stamp, *middle, row.level.name, row.message, *alarms]


def _warn(message: str) -> None:
    print(f"mapval validate: warning: {message}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..bag.timeline import write_timeline
    from ..bag.validate_bags import BagResult, find_bags, validate_bags
    from ..dataset.frame_loop import FrameLoop
    from . import loop_report
    from .validate_rows import COLUMNS

    _check_options(args)
    jobs = _jobs(args, find_bags(args.bag))
    if args.overlays is not None:
        args.overlays.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[FrameRow]] = {}
    incomplete: list[BagResult] = []

    def bag_done(result: BagResult) -> None:
        if result.error is not None and len(jobs) == 1:
            raise result.error  # the one bag asked for cannot be read: nothing is written
        if result.error is not None or result.loss:
            incomplete.append(result)
            _warn(
                f"skipping {result.path}: {worded(result.error, args)}"
                if result.error is not None
                else f"{result.path}: incomplete: {result.loss}"
            )

    with FrameLoop([args.out], label="validate --bag") as loop:
        writer = csv.writer(loop.files[0])
        writer.writerow(LEADING + COLUMNS + TRAILING)
        stream = validate_bags(jobs, args.workers or os.cpu_count() or 1, bag_done, lambda: loop.stopping)
        for _, row in loop.run(stream, lambda validate: validate(), lambda validate, exc: None):
            writer.writerow(_cells(row))
            rows.setdefault(row.bag, []).append(row)
    summary = loop.summary
    stopped = loop_report.conclude(summary, "validated", f"{len(jobs)} bag(s)", _warn)
    if stopped is not None:
        return stopped
    if args.timeline is not None:
        write_timeline(list(rows.items()), jobs[0].settings.alarms, args.timeline)
    frames = [row for bag in rows.values() for row in bag]
    dice = np.array([row.metrics.dice for row in frames if row.metrics and math.isfinite(row.metrics.dice)])
    median = f"{np.median(dice):.3f}" if len(dice) else "n/a"
    validated = sum(row.metrics is not None for row in frames)
    raised = sum(len(row.raised) for row in frames)
    print(
        f"{args.out}: {len(frames)} frames of {len(rows)} bag(s), {validated} validated, {raised} alarm(s) raised; "
        f"dice median {median}" + (f"; {len(incomplete)} bag(s) incomplete" if incomplete else "")
    )
    return EXIT_INCOMPLETE if incomplete else 0
