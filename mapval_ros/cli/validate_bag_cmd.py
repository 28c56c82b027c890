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
import math
import os
import re
import sys
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError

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
_AS_PARAMETER = {"bev": "bev.*", "roi": "roi.mask_file", "occluders": "occluders", "label_encoding": "label_encoding"}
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
    from ..localize.poses import format_number

    named = _CITYSCAPES_NAME.match(row.name)
    cells = [row.bag, str(row.index), row.stamp, row.name, "", named["city"] if named else ""]
    m, pose = row.metrics, row.pose
    if m is None or pose is None:
        cells += ["", "", "", "nan", "nan", "nan", "", "", "", "", "", "", ""]
    else:
        cells += [f"{pose.lat:.8f}", f"{pose.lon:.8f}", f"{pose.heading_deg:.4f}"]
        cells += [format_number(value, 6) for value in (m.ios, m.iom, m.dice)]
        areas = (
            m.tp_area_m2,
            m.fp_area_m2,
            m.fn_area_m2,
            m.map_cells * m.cell_area,
            m.occluded_map_cells * m.cell_area,
        )
        cells += [f"{area:.3f}" for area in areas] + [f"{m.visible_area_m2:.3f}", m.note]
    return cells + [row.level.name, row.message, row.alarm_level.name, "; ".join(row.raised), "; ".join(row.cleared)]


def _warn(message: str) -> None:
    print(f"mapval validate: warning: {message}", file=sys.stderr)


def run(args: argparse.Namespace, columns: tuple[str, ...]) -> int:
    """``columns``: ``mapval validate``'s, which each row has between the bag's and the node's."""
    from ..bag.timeline import write_timeline
    from ..bag.validate_bags import find_bags, validate_bags
    from ..dataset.atomic_output import AtomicOutput, StopSignals

    _check_options(args)
    bags = find_bags(args.bag)
    jobs = _jobs(args, bags)
    if args.overlays is not None:
        args.overlays.mkdir(parents=True, exist_ok=True)
    workers = args.workers or os.cpu_count() or 1
    incomplete = frames = validated = raised = 0
    dice: list[float] = []
    panels: list[tuple[str, list[Any]]] = []
    with ExitStack() as stack:
        out = stack.enter_context(AtomicOutput(args.out))
        stop = stack.enter_context(StopSignals())
        writer = csv.writer(out.file)
        writer.writerow(LEADING + columns + TRAILING)
        for result in validate_bags(jobs, workers, lambda: stop.received is not None):
            if result.error:
                incomplete += 1
                if len(jobs) == 1:
                    raise ConfigError(result.error)
                _warn(f"skipping {result.path}: {result.error}")
                continue
            if result.loss:
                incomplete += 1
                _warn(f"{result.path}: incomplete: {result.loss}")
            writer.writerows(_cells(row) for row in result.rows)
            panels.append((result.rows[0].bag if result.rows else result.path.name, result.rows))
            frames += len(result.rows)
            validated += sum(row.metrics is not None for row in result.rows)
            raised += sum(len(row.raised) for row in result.rows)
            dice += [row.metrics.dice for row in result.rows if row.metrics and math.isfinite(row.metrics.dice)]
        if stop.received is not None:
            if frames:
                out.commit()
            _warn(
                f"stopped by {stop.name}: {args.out} holds the {frames} frames validated so far"
                if frames
                else f"stopped by {stop.name}: no frame validated, {args.out} not written"
            )
            return stop.exit_code
        if not frames:
            raise ConfigError(f"no segmentation frame in {len(jobs)} bag(s); {args.out} not written")
        out.commit()
    if args.timeline is not None:
        write_timeline(panels, jobs[0].settings.alarms, args.timeline)
    median = f"{sorted(dice)[len(dice) // 2]:.3f}" if dice else "n/a"
    print(
        f"{args.out}: {frames} frames of {len(jobs) - incomplete if incomplete else len(jobs)} bag(s), "
        f"{validated} validated; {raised} alarm(s) raised; dice median {median}"
        + (f"; {incomplete} bag(s) incomplete" if incomplete else "")
    )
    return EXIT_INCOMPLETE if incomplete else 0
