"""``mapval convert``: Cityscapes → one rosbag2 MCAP bag per city (see :mod:`mapval_ros.bag.convert`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..bag.options import COMPRESSIONS, IMAGE_MODES, BagError, ConvertOptions, TopicNames
from ..dataset import ALL, FINE_SPLITS
from ..validation.labels import LABEL_ENCODINGS
from . import worded
from .command import add_command

if TYPE_CHECKING:
    from ..bag.convert import BagSummary


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "convert",
        run,
        help="Cityscapes frames to rosbag2 MCAP bags, one per city",
        description="Write one rosbag2 bag (MCAP, version 9) per city under OUT/<city>/, with "
        "mapval_params.yaml for the validator node beside metadata.yaml.",
    )
    parser.add_argument(
        "--cityscapes",
        required=True,
        type=Path,
        metavar="ROOT",
        help="dataset root (leftImg8bit/, gtFine/, camera/, vehicle/)",
    )
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    parser.add_argument("--split", default=ALL, choices=(*FINE_SPLITS, ALL), help="split (default: all)")
    parser.add_argument("--city", nargs="+", metavar="CITY", help="only these cities")
    parser.add_argument(
        "--predictions",
        type=Path,
        metavar="DIR",
        help="predictions folder (Cityscapes results convention) → /segmentation/prediction",
    )
    parser.add_argument(
        "--prediction-encoding",
        default="labelIds",
        choices=LABEL_ENCODINGS,
        help="how the prediction PNGs encode classes (default: labelIds); written as labelIds",
    )
    parser.add_argument(
        "--poses", type=Path, metavar="CSV", help="corrected poses (frame,lat,lon,heading_deg,...) → /gps/fix_corrected"
    )
    parser.add_argument(
        "--images",
        default="raw",
        choices=IMAGE_MODES,
        help="camera images as decoded sensor_msgs/Image rgb8 (raw, default), as the dataset's PNG "
        "bytes in sensor_msgs/CompressedImage on <image topic>/compressed (png), or not at all",
    )
    parser.add_argument(
        "--compress", default="none", choices=COMPRESSIONS, help="MCAP chunk compression (default: none)"
    )
    parser.add_argument(
        "--rate", type=float, default=1.0, metavar="HZ", help="frames per second of bag time (default: 1)"
    )
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="KEY=NAME",
        help=f"rename a topic; keys: {', '.join(TopicNames.keys())}",
    )
    parser.add_argument("--force", action="store_true", help="replace existing bags")
    parser.add_argument(
        "--strict", action="store_true", help="fail on a missing or unreadable file instead of skipping the frame"
    )


def _topic_overrides(items: list[str]) -> dict[str, str]:
    overrides = {}
    for item in items:
        key, sep, name = item.partition("=")
        if not sep or not key or not name:
            raise BagError(f"--topic expects KEY=NAME, got {item!r}")
        overrides[key] = name
    return overrides


def format_summary(summary: BagSummary, args: argparse.Namespace) -> str:
    rate = summary.frames / summary.seconds if summary.seconds > 0 else 0.0
    lines = [
        f"{summary.path}: {summary.frames} frames, {summary.size_bytes / 1e6:.1f} MB, "
        f"{summary.seconds:.1f} s ({rate:.1f} frames/s)"
    ]
    lines += [f"  {topic}: {count} messages" for topic, count in summary.messages.items()]
    if summary.skipped:
        lines.append(f"  skipped {len(summary.skipped)} frames:")
        lines += [f"    {name}: {worded(reason, args)}" for name, reason in summary.skipped]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..bag.convert import convert

    options = ConvertOptions(
        out=args.out,
        split=args.split,
        cities=args.city,
        predictions=args.predictions,
        prediction_encoding=args.prediction_encoding,
        poses=args.poses,
        images=args.images,
        compress=args.compress,
        rate=args.rate,
        force=args.force,
        strict=args.strict,
        topics=TopicNames().with_overrides(_topic_overrides(args.topic)),
    )
    summaries = convert(
        args.cityscapes,
        options,
        warn=lambda text: print(f"mapval convert: warning: {worded(text, args)}", file=sys.stderr),
    )
    for summary in summaries:
        print(format_summary(summary, args))
    return 0
