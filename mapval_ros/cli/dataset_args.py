"""The dataset and search options that ``mapval validate`` and ``mapval localize`` share, and what they set up.

Both walk a Cityscapes-layout split frame by frame against one map, on one BEV
grid with one ROI and occluder set; the options and their checks live here once.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from ..dataset import CityscapesDataset, FrameRef
from ..errors import ConfigError, DatasetError
from ..localize import DEFAULT_RADIUS_M, METHODS
from ..map.coverage import COVERAGE_RADIUS_M
from ..runtime.settings import SPEC_BY_NAME, check_value
from ..validation.grid import BevGrid
from ..validation.labels import OCCLUDER_SETS
from .map_format import add_map_format_option

if TYPE_CHECKING:
    from ..validation.roi import Roi

#: The node's edge_tolerance parameter: its range is the commands' too (a study's tolerance goes to the node).
_TOLERANCE = SPEC_BY_NAME["edge_tolerance"]
#: The node's coverage_radius_m parameter: the same for the coverage radius.
_COVERAGE = SPEC_BY_NAME["coverage_radius_m"]


def add_dataset_options(parser: argparse.ArgumentParser, several_maps: bool = False, required: bool = True) -> None:
    """``--dataset --split --city --map --map-format --roi --bev --occluders``; ``several_maps``: ``--map`` repeats;
    ``required=False``: ``--dataset`` and ``--split`` may be left out (a command that reads bags instead checks)."""
    grid = BevGrid()
    parser.add_argument(
        "--dataset", type=Path, required=required, help="Cityscapes-layout root (leftImg8bit/, gtFine/, ...)"
    )
    parser.add_argument("--split", required=required, help="split folder, or 'all' for train+val+test")
    parser.add_argument(
        "--city",
        action="append",
        default=None,
        help="only this city (repeat for several; default all cities of the split)",
    )
    parser.add_argument(
        "--map",
        type=Path,
        required=True,
        action="append" if several_maps else "store",
        help="OSM file, Lanelet2 map (.osm) or road index"
        + ("; repeat for several, each frame uses the first that covers it" if several_maps else ""),
    )
    add_map_format_option(parser)
    parser.add_argument("--roi", type=Path, default=None, help="region-of-interest mask PNG, non-zero inside")
    parser.add_argument(
        "--bev",
        default=None,
        metavar="XMIN,XMAX,HALFWIDTH,CELL",
        help=f"BEV grid in metres (default {grid.x_min:g},{grid.x_max:g},{grid.half_width:g},{grid.cell:g})",
    )
    parser.add_argument(
        "--occluders",
        choices=sorted(OCCLUDER_SETS),
        default="ground",
        help="labels that hide the ground: 'ground' (all but flat ground, default) or the paper's set",
    )


def add_edge_tolerance_option(parser: argparse.ArgumentParser, default_text: str) -> None:
    """``--edge-tolerance M``: error cells this near the map's road edge are not counted (``dest`` None when not
    given, so a command can tell a default from a choice; ``default_text`` says what it then is)."""
    parser.add_argument(
        "--edge-tolerance",
        type=float,
        default=None,
        metavar="M",
        help=f"map-edge tolerance in metres, {_TOLERANCE.low:g} to {_TOLERANCE.high:g} (the node's range): FP within "
        "it of the map's road and FN within it of the map's edge are not counted, as the map's own edge error puts "
        f"them there ({default_text})",
    )


def edge_tolerance(value: float | None, default: float) -> float:
    """``--edge-tolerance``'s value, ``default`` when not given; refuses one no grid can use (ConfigError)."""
    return default if value is None else checked_edge_tolerance(value, "--edge-tolerance")


def checked_edge_tolerance(value: float, what: str) -> float:
    """A map-edge tolerance ``what`` names (an option, a file's parameter), refused (ConfigError) outside the range
    of the node's parameter (:mod:`~mapval_ros.runtime.settings`): a study's tolerance goes to the node in its
    thresholds.yaml, and a tolerance is one concept, checked in one place."""
    return _checked_metres(_TOLERANCE.name, value, what)


def add_coverage_radius_option(parser: argparse.ArgumentParser, note: str) -> None:
    """``--coverage-radius M``: a frame with no map road within it of its pose is not judged (``dest`` None when not
    given: :func:`coverage_radius` then gives the node's default; ``note`` says what else the command does with it)."""
    parser.add_argument(
        "--coverage-radius",
        type=float,
        default=None,
        metavar="M",
        help=f"coverage radius in metres, {_COVERAGE.low:g} to {_COVERAGE.high:g} (the node's coverage_radius_m): a "
        "frame whose pose (before correction) has no map road centreline within it is measured but not judged: a "
        f"road the map lacks, or a pose that far off (default {COVERAGE_RADIUS_M:g}, the node's; {note})",
    )


def coverage_radius(value: float | None) -> float:
    """``--coverage-radius``'s value, the node's default when not given; refuses one the node would (ConfigError)."""
    return COVERAGE_RADIUS_M if value is None else checked_coverage_radius(value, "--coverage-radius")


def checked_coverage_radius(value: float, what: str) -> float:
    """A coverage radius ``what`` names, refused (ConfigError) outside the node's parameter's range, as
    :func:`checked_edge_tolerance` does for the tolerance."""
    return _checked_metres(_COVERAGE.name, value, what)


def _checked_metres(parameter: str, value: float, what: str) -> float:
    """``value`` for the node's ``parameter``, which ``what`` names; ConfigError outside its range."""
    if check_value(parameter, value):
        spec = SPEC_BY_NAME[parameter]
        raise ConfigError(f"{what} must be a number of metres in [{spec.low:g}, {spec.high:g}], got {value}")
    return value


def add_search_options(parser: argparse.ArgumentParser) -> None:
    """``--method`` and ``--search-radius``: ``mapval localize``'s, and ``mapval validate --correct``'s."""
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="dense",
        help="dense: all shifts by correlation (default); grid: the paper's grid over the roads",
    )
    parser.add_argument(
        "--search-radius",
        type=float,
        default=DEFAULT_RADIUS_M,
        metavar="M",
        help=f"GPS error the search may undo, metres (default {DEFAULT_RADIUS_M:g})",
    )


class DatasetRun(NamedTuple):
    """What the dataset options select: the frames, and the ROI and grid to validate them on."""

    frames: list[FrameRef]
    roi: Roi | None
    grid: BevGrid


def open_dataset_run(args: argparse.Namespace) -> DatasetRun:
    """Check ``--out`` and the dataset options; raises a MapvalError (one line, exit 2) for a user's mistake."""
    from ..validation.roi import Roi

    if not args.out.parent.is_dir():
        raise ConfigError(f"--out {args.out}: directory {args.out.parent} does not exist")
    frames = CityscapesDataset(args.dataset).frames(args.split, args.city)
    if not frames:
        raise DatasetError(f"no frames in split {args.split!r} of {args.dataset}")
    roi = Roi.from_mask(args.roi) if args.roi is not None else None
    grid = BevGrid.parse(args.bev) if args.bev is not None else BevGrid()
    return DatasetRun(frames, roi, grid)
