"""The node's process: ``ros2 run mapval_ros mapval_validator [--ros-args ...]``, ``mapval node``, ``python -m``.

Its own command line is only ``--help``; everything for ROS goes after
``--ros-args``. Errors in either, and a node that cannot start (a bad
parameter, an unreadable map), are one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.utilities import remove_ros_args

from ..errors import ConfigError, MapvalError
from ..memory import NODE_TRIM_THRESHOLD_BYTES, keep_freed_buffers
from ..runtime.settings import NODE_NAME
from .executor import node_executor
from .param_files import resolve_param_files
from .teardown import shut_down, spin
from .transport import use_shipped_profile
from .usage import DESCRIPTION, usage_epilog
from .validator import ValidatorNode


def _argument_parser() -> argparse.ArgumentParser:
    """The node's own command line: nothing but --help; everything for ROS goes after --ros-args."""
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        description=DESCRIPTION,
        epilog=usage_epilog(),
        usage=f"{NODE_NAME} [-h] [--ros-args ...]",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run mapval_ros mapval_validator [--ros-args ...]`` (also ``validator``) / ``mapval node``."""
    argv = resolve_param_files(list(args) if args is not None else sys.argv)
    use_shipped_profile()  # the overlays are 6 MiB: node/transport.py
    keep_freed_buffers(NODE_TRIM_THRESHOLD_BYTES)  # each frame's buffers reuse the last one's pages: memory.py
    try:
        own = remove_ros_args(argv)[1:]
        _, unknown = _argument_parser().parse_known_args(own)  # --help prints the usage and exits 0 here
        if unknown:
            raise ConfigError(
                f"unrecognized arguments: {' '.join(unknown)} (ROS arguments go after --ros-args; see --help)"
            )
        rclpy.init(args=argv)
    except _rclpy.RCLError as exc:  # a malformed -p, -r or --params-file
        print(f"{NODE_NAME}: error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return 2
    try:
        node = ValidatorNode()
    except (MapvalError, rclpy.exceptions.ParameterException) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        shut_down()
        return 2
    spin(node, node_executor(node))  # keeps its wait set between wakes: node/executor.py
    return 0


if __name__ == "__main__":
    sys.exit(main())
