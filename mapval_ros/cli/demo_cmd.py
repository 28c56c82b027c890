"""``mapval demo``: replay the sample bag through the validator node and watch its diagnostics."""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from ..errors import ConfigError
from .command import add_command

#: The sample bag of a source checkout (``bags/`` beside the package).
SAMPLE_DIR = Path(__file__).resolve().parents[2] / "bags"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "demo",
        run,
        help="run the validator node on the sample bag and show its diagnostics",
        description="Start the validator node and the replayer as separate processes on localhost, show the "
        "node's diagnostics, write its overlays and a summary. The bag is --bag, else the sample in "
        "bags/, else one generated on the spot from the synthetic town.",
    )
    parser.add_argument("--bag", type=Path, help="a bag converted by mapval convert (default: the sample)")
    parser.add_argument("--map", type=Path, help="the map of the bag (default: the .osm in or beside the bag)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("mapval_demo"),
        help="where the overlays, logs and summary.json go (default: ./mapval_demo)",
    )
    parser.add_argument(
        "--segmentation",
        choices=("prediction", "ground_truth"),
        default="prediction",
        help="which segmentation topic to validate (default: prediction)",
    )
    parser.add_argument("--rate", type=float, default=1.0, help="replay speed factor (default: 1)")


def run(args: argparse.Namespace) -> int:
    from ..tools.demo import run_demo
    from ..tools.demo_plan import find_sample, generate_sample, prepare, sample_at

    # Every input is checked before a process starts or a file is written.
    if args.map is not None and args.bag is None:
        raise ConfigError("--map needs --bag")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ConfigError(f"--rate must be a positive factor, got {args.rate:g}")
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out {args.out} exists and is not a folder")
    sample = sample_at(args.bag, args.map) if args.bag is not None else find_sample(SAMPLE_DIR)
    plan = prepare(sample, args.segmentation, args.rate) if sample is not None else None
    args.out.mkdir(parents=True, exist_ok=True)
    if plan is None:
        print(
            f"mapval demo: no sample bag in {SAMPLE_DIR}; making it from the synthetic town ...",
            file=sys.stderr,
            flush=True,
        )
        plan = prepare(
            generate_sample(Path(tempfile.mkdtemp(prefix="sample_", dir=args.out))), args.segmentation, args.rate
        )
    summary = run_demo(plan, args.out)
    for line in summary.lines():
        print(line)
    return 0 if summary.frames_validated > 0 else 1
