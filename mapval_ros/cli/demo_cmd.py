"""``mapval demo``: replay the sample bag through the validator node and watch its diagnostics."""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from ..errors import ConfigError

#: The sample bag of a source checkout (``bags/`` beside the package).
SAMPLE_DIR = Path(__file__).resolve().parents[2] / "bags"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="run the validator node on the sample bag and show its diagnostics",
        description="Start the validator node and the replayer as separate processes on localhost, show the "
                    "node's diagnostics, write its overlays and a summary. The bag is --bag, else the sample in "
                    "bags/, else one generated on the spot from the synthetic town.")
    parser.add_argument("--bag", type=Path, help="a bag converted by mapval convert (default: the sample)")
    parser.add_argument("--map", type=Path, help="the map of the bag (default: the .osm in or beside the bag)")
    parser.add_argument("--out", type=Path, default=Path("mapval_demo"),
                        help="where the overlays, logs and summary.json go (default: ./mapval_demo)")
    parser.add_argument("--segmentation", choices=("prediction", "ground_truth"), default="prediction",
                        help="which segmentation topic to validate (default: prediction)")
    parser.add_argument("--rate", type=float, default=1.0, help="replay speed factor (default: 1)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..tools.demo import find_sample, generate_sample, run_demo, sample_at

    if args.map is not None and args.bag is None:
        raise ConfigError("--map needs --bag")
    sample = sample_at(args.bag, args.map) if args.bag is not None else find_sample(SAMPLE_DIR)
    args.out.mkdir(parents=True, exist_ok=True)
    if sample is None:
        print(f"mapval demo: no sample bag in {SAMPLE_DIR}; making it from the synthetic town ...",
              file=sys.stderr, flush=True)
        sample = generate_sample(Path(tempfile.mkdtemp(prefix="sample_", dir=args.out)))
    summary = run_demo(sample, args.out, args.segmentation, args.rate)
    for line in summary.lines():
        print(line)
    return 0 if summary.frames_validated > 0 else 1
