"""``mapval monitor``: a live terminal view of the validator's diagnostics."""

from __future__ import annotations

import argparse
import math

from ..errors import ConfigError
from .command import add_command


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "monitor",
        run,
        help="live view of /diagnostics (levels in colour on a terminal)",
        description="Show the newest status of every diagnostic name on the topic. On a terminal the view "
        "redraws in place; otherwise one plain line per status when its level or message changes.",
    )
    parser.add_argument("--topic", default="/diagnostics", help="DiagnosticArray topic (default: /diagnostics)")
    parser.add_argument(
        "--prefix", default="", help="only statuses whose name starts with this (e.g. mapval_validator)"
    )
    parser.add_argument("--duration", type=float, default=math.inf, help="stop after this many seconds")
    parser.add_argument("--once", action="store_true", help="stop after the first DiagnosticArray")


def run(args: argparse.Namespace) -> int:
    from ..tools.monitor import monitor

    if not args.duration > 0:
        raise ConfigError(f"--duration must be positive, got {args.duration}")
    view = monitor(args.topic, args.prefix, args.duration, args.once)
    return 0 if view.arrays or not args.once else 1
