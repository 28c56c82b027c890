"""The dataset options that ``mapval validate`` and ``mapval localize`` share, and what they set up.

Both walk a Cityscapes-layout split frame by frame against one map, on one BEV
grid with one ROI and occluder set; the options and their checks live here once.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import NamedTuple

from ..bev import BevGrid
from ..dataset import CityscapesDataset, FrameRef
from ..errors import ConfigError, DatasetError
from ..geo import GeoPose
from ..labels import OCCLUDER_SETS
from ..roi import Roi
from .map_format import add_map_format_option

_M_PER_DEG_LAT = 111_320.0


def add_dataset_options(parser: argparse.ArgumentParser, several_maps: bool = False) -> None:
    """``--dataset --split --city --map --map-format --roi --bev --occluders``; ``several_maps``: ``--map`` repeats."""
    grid = BevGrid()
    parser.add_argument("--dataset", type=Path, required=True, help="Cityscapes-layout root (leftImg8bit/, gtFine/, ...)")
    parser.add_argument("--split", required=True, help="split folder, or 'all' for train+val+test")
    parser.add_argument("--city", action="append", default=None,
                        help="only this city (repeat for several; default all cities of the split)")
    parser.add_argument("--map", type=Path, required=True, action="append" if several_maps else "store",
                        help="OSM file, Lanelet2 map (.osm) or road index"
                             + ("; repeat for several, each frame uses the first that covers it" if several_maps else ""))
    add_map_format_option(parser)
    parser.add_argument("--roi", type=Path, default=None, help="region-of-interest mask PNG, non-zero inside")
    parser.add_argument("--bev", default=None, metavar="XMIN,XMAX,HALFWIDTH,CELL",
                        help=f"BEV grid in metres (default {grid.x_min:g},{grid.x_max:g},{grid.half_width:g},{grid.cell:g})")
    parser.add_argument("--occluders", choices=sorted(OCCLUDER_SETS), default="ground",
                        help="labels that hide the ground: 'ground' (all but flat ground, default) or the paper's set")


class DatasetRun(NamedTuple):
    """What the dataset options select: the frames, and the ROI and grid to validate them on."""

    frames: list[FrameRef]
    roi: Roi | None
    grid: BevGrid


def open_dataset_run(args: argparse.Namespace) -> DatasetRun:
    """Check ``--out`` and the dataset options; raises a MapvalError (one line, exit 2) for a user's mistake."""
    if not args.out.parent.is_dir():
        raise ConfigError(f"--out {args.out}: directory {args.out.parent} does not exist")
    frames = CityscapesDataset(args.dataset).frames(args.split, args.city)
    if not frames:
        raise DatasetError(f"no frames in split {args.split!r} of {args.dataset}")
    roi = Roi.from_mask(args.roi) if args.roi is not None else None
    grid = BevGrid.parse(args.bev) if args.bev is not None else BevGrid()
    return DatasetRun(frames, roi, grid)


class MapExtent:
    """The map's road extent grown by how far a frame can reach (its view, plus a search radius when correcting).

    A pose outside it cannot see a road of the map: its vehicle JSON (or pose
    file) is wrong for this map, and a number computed there would say nothing.
    """

    def __init__(self, bbox: tuple[float, float, float, float], reach_m: float) -> None:
        self.bbox = bbox
        self.reach_m = reach_m
        min_lon, min_lat, max_lon, max_lat = bbox
        dlat = reach_m / _M_PER_DEG_LAT
        # A degree of longitude is shortest at the box's highest latitude: its margin is the widest, so no
        # pose within reach anywhere along the box is refused.
        coslat = max(math.cos(math.radians(max(abs(min_lat), abs(max_lat)))), 1e-6)
        dlon = reach_m / (_M_PER_DEG_LAT * coslat)
        self._box = (min_lon - dlon, min_lat - dlat, max_lon + dlon, max_lat + dlat)

    def check(self, name: str, pose: GeoPose) -> None:
        """Raise DatasetError when ``pose`` lies outside the grown extent."""
        min_lon, min_lat, max_lon, max_lat = self._box
        if not (min_lat <= pose.lat <= max_lat and min_lon <= pose.lon <= max_lon):
            b = self.bbox
            raise DatasetError(f"{name}: position {pose.lat:.6f}, {pose.lon:.6f} is more than {self.reach_m:.0f} m "
                               f"outside the map's roads (lat {b[1]:.5f}..{b[3]:.5f}, lon {b[0]:.5f}..{b[2]:.5f})")
