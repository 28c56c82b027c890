"""``mapval synth``: generate a Cityscapes-layout dataset over a map, with predictions and a truth file."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..camera import CameraModel
from ..errors import ConfigError
from ..progress import Progress
from ..synth.generate import PREDICTIONS_DIR, TRUTH_FILE, parse_size, synthesize


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth", help="generate ray-cast Cityscapes-like frames over a map (labels, images, JSON, predictions)",
        description="Ray-cast a real Cityscapes calibration over the map's roads: ground-truth labelIds and colour "
                    "PNGs, camera images, camera and vehicle JSON in the Cityscapes layout, predictions with injected "
                    f"false-positive/false-negative road in ROOT/{PREDICTIONS_DIR}/, truths in ROOT/{TRUTH_FILE}. "
                    "Without --map a small town of its own is written to ROOT/town.osm and used.")
    parser.add_argument("--map", type=Path, default=None, help="OSM file or road index (default: write the town)")
    parser.add_argument("--out", type=Path, required=True, help="dataset root to write (created)")
    parser.add_argument("--city", default=None,
                        help="city folder and name prefix (default: darmstadt for the town, else the map name's first word)")
    parser.add_argument("--split", default="val", help="split folder (default val)")
    parser.add_argument("--frames", type=int, default=6, help="number of frames (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="random seed: poses, cars, errors, noise, the town")
    parser.add_argument("--gps-noise", type=float, default=0.0, metavar="M",
                        help="σ of the GPS error written to the vehicle JSON, metres east and north (default 0)")
    parser.add_argument("--heading-noise", type=float, default=0.0, metavar="DEG",
                        help="σ of the heading error written to the vehicle JSON, degrees (default 0)")
    parser.add_argument("--size", default="2048x1024", help="image size WIDTHxHEIGHT, 2:1 (default 2048x1024)")
    parser.add_argument("--camera", type=Path, default=None,
                        help="a Cityscapes camera JSON to use (default: the aachen_000001_000019 calibration)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    size = parse_size(args.size)
    calibration = None
    if args.camera is not None:
        calibration = CameraModel.from_json(args.camera).to_json_dict()
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out {args.out} exists and is not a directory")
    bar = Progress(args.frames, label="synth")
    try:
        frames = synthesize(args.out, args.map, city=args.city, split=args.split, frames=args.frames,
                            seed=args.seed, gps_noise_m=args.gps_noise, heading_noise_deg=args.heading_noise,
                            size=size, calibration=calibration, progress=bar.update)
    finally:
        bar.close()
    kinds = [e["kind"] for f in frames for e in f.errors]
    print(f"{args.out}: {len(frames)} frames of {size[0]}x{size[1]} in {args.split}/{frames[0].city} "
          f"({kinds.count('fp')} with false-positive road, {kinds.count('fn')} with false-negative road), "
          f"truths in {args.out / TRUTH_FILE}")
    return 0

