"""``--map-format``: how the commands that open a map read it (``open_map``'s ``map_format``)."""

from __future__ import annotations

import argparse

from ..map import MAP_FORMATS


def add_map_format_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--map-format",
        choices=MAP_FORMATS,
        default="auto",
        help="how to read the map: auto (default: an .osm with type=lanelet relations is a Lanelet2 "
        "HD map, a SQLite file a road index, anything else OpenStreetMap), osm or lanelet2",
    )
