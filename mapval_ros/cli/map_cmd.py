"""``mapval map info|index|render``: look into a street map, index it once, draw it around a point."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError, MapError
from ..map import open_map
from .command import add_command
from .map_format import add_map_format_option

if TYPE_CHECKING:
    from ..map import RoadSource


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "map",
        help="street map: info, road index, picture",
        description="OpenStreetMap roads or Lanelet2 lanes: statistics, a road index for fast tiles, a picture.",
    )
    sub = parser.add_subparsers(dest="map_command", metavar="ACTION", required=True)

    info = add_command(sub, "info", run_info, help="roads, length, area, bbox, width sources, what was left out")
    info.add_argument(
        "file", type=Path, help=".osm, .osm.pbf, .osm.gz, .osm.bz2, a Lanelet2 map (.osm) or a road index (.sqlite)"
    )
    info.add_argument("--json", action="store_true", help="print the statistics as JSON")
    _config_arg(info)

    index = add_command(sub, "index", run_index, help="write the roads once into a SQLite road index")
    index.add_argument("file", type=Path, help=".osm, .osm.pbf, .osm.gz, .osm.bz2 or a Lanelet2 map (.osm)")
    index.add_argument("-o", "--output", type=Path, required=True, help="the index to write (e.g. REGION.roads.sqlite)")
    _config_arg(index)

    render = add_command(sub, "render", run_render, help="draw the road area around a point as a PNG")
    render.add_argument("file", type=Path, help="an OSM file, a Lanelet2 map or a road index")
    render.add_argument("--lat", type=float, required=True, help="centre latitude (degrees)")
    render.add_argument("--lon", type=float, required=True, help="centre longitude (degrees)")
    render.add_argument(
        "--heading",
        type=float,
        default=None,
        help="compass heading (degrees clockwise from north) to point up; default north up",
    )
    render.add_argument("--radius", type=float, default=100.0, help="half the picture's width, metres (default 100)")
    render.add_argument("--size", type=int, default=800, help="picture width and height in pixels (default 800)")
    render.add_argument("-o", "--output", type=Path, required=True, help="the PNG to write")
    _config_arg(render)


def _config_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="road classes, lanelet subtypes and width table (default: the packaged config/roads.yaml)",
    )
    add_map_format_option(parser)


def _open(args: argparse.Namespace) -> RoadSource:
    from ..map import RoadConfig

    config = RoadConfig.load(args.config) if args.config is not None else None
    return open_map(args.file, config, args.map_format)


def run_info(args: argparse.Namespace) -> int:
    with _open(args) as source:
        stats = source.stats
    if args.json:
        print(json.dumps(stats.to_dict(), indent=2, sort_keys=True))
    else:
        print("\n".join(stats.lines()))
    return 0


def run_index(args: argparse.Namespace) -> int:
    from ..map import FileRoadSource, IndexRoadSource, write_index

    if args.output.resolve() == args.file.resolve():
        raise MapError(f"{args.output}: the index would overwrite its source")
    if not args.output.parent.is_dir():
        raise MapError(f"{args.output}: directory {args.output.parent} does not exist")
    source = _open(args)
    if isinstance(source, IndexRoadSource):
        source.close()
        raise MapError(f"{args.file}: is already a road index; give the map file it was built from")
    assert isinstance(source, FileRoadSource)
    seconds = write_index(source, args.output)
    stats = source.stats
    rate = stats.road_pieces / seconds if seconds > 0 else math.inf
    roads = (
        f"{stats.road_lanelets} road lanelets"
        if stats.road_lanelets
        else f"{stats.road_ways} road ways ({stats.road_pieces} pieces), {stats.road_areas} areas"
    )
    print(f"{args.output}: {roads}, written in {seconds:.2f} s ({rate:.0f} pieces/s)")
    return 0


def run_render(args: argparse.Namespace) -> int:
    import cv2

    from ..map.render import render_tile

    if not 0 < args.radius <= 5000 or not math.isfinite(args.radius):
        raise ConfigError(f"--radius must be in (0, 5000] m, got {args.radius}")
    if not 64 <= args.size <= 8192:
        raise ConfigError(f"--size must be 64..8192 pixels, got {args.size}")
    if args.heading is not None and not math.isfinite(args.heading):
        raise ConfigError(f"--heading must be a number of degrees, got {args.heading}")
    if args.output.suffix.lower() != ".png":
        raise ConfigError(f"{args.output}: the picture is written as PNG; name it .png")
    with _open(args) as source:
        min_lon, min_lat, max_lon, max_lat = source.bbox
        tile = source.tile(args.lat, args.lon, args.radius * math.sqrt(2.0))
    if len(tile) == 0:
        raise MapError(
            f"no roads within {args.radius:.0f} m of {args.lat:.6f}, {args.lon:.6f}; the map's roads span "
            f"lon {min_lon:.5f}..{max_lon:.5f}, lat {min_lat:.5f}..{max_lat:.5f}"
        )
    image = render_tile(tile, args.radius, args.heading, args.size)
    try:
        ok = cv2.imwrite(str(args.output), image)
    except cv2.error as exc:
        raise MapError(f"{args.output}: cannot write the picture: {exc}") from exc
    if not ok:
        raise MapError(f"{args.output}: cannot write the picture (does the directory exist?)")
    print(
        f"{args.output}: {len(tile)} roads within {args.radius:.0f} m, "
        f"{f'heading {args.heading:.1f} deg up' if args.heading is not None else 'north up'}"
    )
    return 0
