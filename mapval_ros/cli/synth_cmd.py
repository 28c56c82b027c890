"""``mapval synth``: generate a Cityscapes-layout dataset over a map, with predictions and a truth file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError
from ..progress import Progress
from ..synth.options import DEFAULT_ERRORS, parse_errors, parse_size
from ..synth.truth import ERROR_MAP_FILE, PREDICTIONS_DIR, TRUTH_FILE
from ..validation.camera import CameraModel
from .command import add_command
from .map_format import add_map_format_option

if TYPE_CHECKING:
    from ..synth.map_error import MapError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "synth",
        run,
        help="generate ray-cast Cityscapes-like frames over a map (labels, images, JSON, predictions)",
        description="Ray-cast a real Cityscapes calibration over the map's roads: ground-truth labelIds and colour "
        "PNGs, camera images, camera and vehicle JSON in the Cityscapes layout, predictions with injected "
        f"false-positive/false-negative road in ROOT/{PREDICTIONS_DIR}/, truths in ROOT/{TRUTH_FILE}. "
        "Without --map a small town of its own is written to ROOT/town.osm and used.",
    )
    parser.add_argument(
        "--map", type=Path, default=None, help="OSM file, Lanelet2 map (.osm) or road index (default: write the town)"
    )
    add_map_format_option(parser)
    parser.add_argument("--out", type=Path, required=True, help="dataset root to write (created)")
    parser.add_argument(
        "--city",
        default=None,
        help="city folder and name prefix (default: darmstadt for the town, else the map name's first word)",
    )
    parser.add_argument("--split", default="val", help="split folder (default val)")
    parser.add_argument("--frames", type=int, default=6, help="number of frames (default 6)")
    parser.add_argument(
        "--seed", type=int, default=0, help="random seed of the drive: poses, parked cars, prediction errors, GPS noise"
    )
    parser.add_argument(
        "--world-seed",
        type=int,
        default=None,
        help="random seed of the world: the town and the map error (default --seed); several drives over one "
        "erroneous world: the same --world-seed, another --seed each",
    )
    parser.add_argument(
        "--gps-noise",
        type=float,
        default=0.0,
        metavar="M",
        help="σ of the GPS error written to the vehicle JSON, metres east and north (default 0)",
    )
    parser.add_argument(
        "--heading-noise",
        type=float,
        default=0.0,
        metavar="DEG",
        help="σ of the heading error written to the vehicle JSON, degrees (default 0)",
    )
    parser.add_argument("--size", default="2048x1024", help="image size WIDTHxHEIGHT, 2:1 (default 2048x1024)")
    parser.add_argument(
        "--camera",
        type=Path,
        default=None,
        help="a Cityscapes camera JSON to use (default: the aachen_000001_000019 calibration)",
    )
    parser.add_argument(
        "--errors",
        default=DEFAULT_ERRORS,
        metavar="SCHEDULE",
        help="prediction error per frame, repeated cyclically: a comma list of fp (false-positive "
        "road), fn (false-negative road) or none, each optionally with :LENGTHxWIDTH metres "
        f"(default 8x3) and *COUNT, e.g. none*2,fp:16x5*4,none*5 (default {DEFAULT_ERRORS})",
    )
    world = parser.add_argument_group(
        "map error", "draw the frames from a world that differs from the map the way real OSM does (seeded)"
    )
    world.add_argument(
        "--map-shift",
        type=float,
        default=0.0,
        metavar="M",
        help="σ of each road's lateral offset in the world, metres (default 0)",
    )
    world.add_argument(
        "--map-width",
        default="1,1",
        metavar="LOW,HIGH",
        help="each road's world width is its map width times a factor uniform in LOW..HIGH (default 1,1)",
    )
    world.add_argument(
        "--unmapped-service",
        type=float,
        default=0.0,
        metavar="SHARE",
        help="share of the service roads the map lacks (0–1, default 0): the map to validate with is "
        f"then written to ROOT/{ERROR_MAP_FILE}",
    )


def _map_error(args: argparse.Namespace) -> MapError:
    try:
        low, high = (float(v) for v in args.map_width.split(","))
    except ValueError:
        raise ConfigError(f"--map-width must be LOW,HIGH, e.g. 0.75,1.3, not {args.map_width!r}") from None
    from ..synth.map_error import MapError

    return MapError(args.map_shift, (low, high), args.unmapped_service)


def run(args: argparse.Namespace) -> int:
    from ..synth.generate import synthesize

    size = parse_size(args.size)
    schedule = parse_errors(args.errors)
    map_error = _map_error(args)
    calibration = None
    if args.camera is not None:
        calibration = CameraModel.from_json(args.camera).to_json_dict()
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out {args.out} exists and is not a directory")
    bar = Progress(args.frames, label="synth")
    try:
        frames = synthesize(
            args.out,
            args.map,
            city=args.city,
            split=args.split,
            frames=args.frames,
            seed=args.seed,
            gps_noise_m=args.gps_noise,
            heading_noise_deg=args.heading_noise,
            size=size,
            calibration=calibration,
            errors=schedule,
            progress=bar.update,
            map_format=args.map_format,
            map_error=map_error,
            world_seed=args.world_seed,
        )
    finally:
        bar.close()
    kinds = [e["kind"] for f in frames for e in f.errors]
    print(
        f"{args.out}: {len(frames)} frames of {size[0]}x{size[1]} in {args.split}/{frames[0].city} "
        f"({kinds.count('fp')} with false-positive road, {kinds.count('fn')} with false-negative road), "
        f"truths in {args.out / TRUTH_FILE}"
    )
    if map_error.unmapped_service > 0:
        print(f"  the map lacks some service roads of the world: validate against {args.out / ERROR_MAP_FILE}")
    missed = [f for f in frames if not f.scheduled_error.startswith("none") and not f.errors]
    for frame in missed:
        print(
            f"  {frame.name}: no place for the scheduled {frame.scheduled_error} error (the prediction is clean); "
            "try another --seed or a smaller patch"
        )
    return 0
