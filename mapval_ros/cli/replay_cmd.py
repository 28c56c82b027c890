"""``mapval replay``: play a rosbag2 bag into ROS 2 (our ``ros2 bag play``; see :mod:`mapval_ros.tools.replay`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..runtime.settings import RELIABILITIES
from .command import add_command


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "replay",
        run,
        help="play a rosbag2 bag into ROS 2 at bag timing (raw CDR, no deserialisation)",
        description="Publish every message of BAG at its bag time. Topics whose message type is not "
        "installed are skipped with a warning. Run with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
        "to keep discovery on this machine.",
    )
    parser.add_argument("bag", type=Path, metavar="BAG", help="bag directory (metadata.yaml + .mcap)")
    parser.add_argument("--rate", type=float, default=1.0, metavar="R", help="playback speed factor (default: 1)")
    parser.add_argument("--loop", action="store_true", help="play again from the start until Ctrl-C")
    parser.add_argument("--topics", nargs="+", metavar="T", help="only these topics")
    parser.add_argument("--remap", nargs="+", default=[], metavar="OLD:=NEW", help="publish topic OLD as NEW")
    parser.add_argument("--clock", action="store_true", help="publish bag time on /clock (for use_sim_time)")
    parser.add_argument(
        "--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds of the bag"
    )
    parser.add_argument("--qos", choices=RELIABILITIES, help="override the recorded reliability of every topic")
    parser.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="before playing, wait until every topic has N subscribers (default: 0, do not wait)",
    )
    parser.add_argument(
        "--wait-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="give up waiting for subscribers after S seconds (exit 2; default: 30)",
    )


def run(args: argparse.Namespace) -> int:
    from ..tools.replay import ReplayOptions, parse_remaps, replay

    options = ReplayOptions(
        bag=args.bag,
        rate=args.rate,
        loop=args.loop,
        topics=args.topics,
        remap=parse_remaps(args.remap),
        clock=args.clock,
        start_offset=args.start_offset,
        qos=args.qos,
        wait_for_subscribers=args.wait_for_subscribers,
        wait_timeout=args.wait_timeout,
    )
    report = replay(options, warn=lambda text: print(f"mapval replay: warning: {text}", file=sys.stderr))
    total = sum(report.published.values())
    print(
        f"{args.bag}: published {total} messages"
        + (f" in {report.loops} loops" if report.loops > 1 else "")
        + ": "
        + ", ".join(f"{topic} {n}" for topic, n in report.published.items())
    )
    return 0
