"""``mapval node``: run the validator node (the same as ``ros2 run mapval_ros mapval_validator``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError
from ..map import MAP_FORMATS
from ..runtime.settings import NODE_NAME
from .command import add_command


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers,
        "node",
        run,
        help="run the online validator node (mapval_validator)",
        description="Run the validator node. Defaults come from the shipped config/validator.yaml; "
        "everything after --ros-args is passed to ROS (--params-file, -p name:=value, "
        "-r from:=to remaps). Example: mapval node --map town.osm --ros-args "
        "-r segmentation:=/segmentation/prediction -r fix:=/gps/fix. "
        "mapval_validator --help lists the parameters and topics.",
    )
    parser.add_argument(
        "--map", type=Path, help="road map (.osm, .osm.pbf, Lanelet2 .osm or road index); sets -p map_file:=PATH"
    )
    parser.add_argument(
        "--map-format",
        choices=MAP_FORMATS,
        default=None,
        help="how to read the map (auto, osm, lanelet2); sets -p map_format:=FORMAT",
    )
    parser.add_argument(
        "--params-file",
        type=Path,
        action="append",
        default=[],
        help="a ROS parameters file (repeatable; later files override earlier ones)",
    )
    parser.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        metavar="ARG",
        help="everything after it goes to ROS: --params-file F, -p name:=value, -r from:=to",
    )


def node_argv(args: argparse.Namespace) -> list[str]:
    """The ROS command line for the node: our options first, then the user's --ros-args."""
    ros = ["--ros-args"]
    for path in args.params_file:
        if not path.is_file():
            raise ConfigError(f"parameters file {path} not found")
        ros += ["--params-file", str(path)]
    if args.map is not None:
        ros += ["-p", f"map_file:={args.map}"]
    if args.map_format is not None:
        ros += ["-p", f"map_format:={args.map_format}"]
    return [NODE_NAME] + ros + list(args.ros_args)


def run(args: argparse.Namespace) -> int:
    from ..node.main import main

    return main(node_argv(args))
