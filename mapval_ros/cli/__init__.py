"""The ``mapval`` command line: one entry point, one module per subcommand.

Each module in ``_COMMAND_MODULES`` has ``register(subparsers)``, which adds its
parser with :func:`~mapval_ros.cli.command.add_command`: ``func`` is its ``run(args) -> int``. A user's mistake (a
:class:`~mapval_ros.errors.MapvalError`) prints one line on stderr and exits 2;
Ctrl-C exits 130. The library says things in its own terms: an error
(:class:`~mapval_ros.errors.ParameterError` and any that names ``parameters``) names values
by the library's names, which the command line words with the flags that set them; the library's warnings (``logging``)
become ``mapval <command>: warning: ...`` lines on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
from collections.abc import Iterator, Sequence

from .. import __version__
from ..errors import MapvalError, Worded
from ..phases import phase

_COMMAND_MODULES: tuple[str, ...] = (
    "map_cmd",
    "convert_cmd",
    "replay_cmd",
    "node_cmd",
    "monitor_cmd",
    "demo_cmd",
    "synth_cmd",
    "validate_cmd",
    "localize_cmd",
    "study_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mapval",
        description="Street-map based validation of semantic segmentation (von Rueden et al., ICPR 2020).",
    )
    parser.add_argument("--version", action="version", version=f"mapval {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    command = "mapval"
    args: argparse.Namespace | None = None
    try:
        # A Ctrl-C in the middle of an import can land in importlib's lock bookkeeping, where Python
        # prints "Exception ignored" and carries on; held back until every command is imported, it
        # arrives as an ordinary KeyboardInterrupt.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            parser = build_parser()
            phase("imports")
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        args = parser.parse_args(argv)
        command = f"mapval {args.command}"
        with _library_warnings(command):
            return int(args.func(args) or 0)
    except MapvalError as exc:
        print(f"{command}: error: {worded(exc, args)}", file=sys.stderr)
        return 2
    except OSError as exc:  # the machine, not the input: a full disk, a folder that cannot be written
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130


def worded(said: MapvalError | str, args: argparse.Namespace | None) -> str:
    """An error's message or a warning's text; a library parameter it names (:class:`~mapval_ros.errors.Worded`)
    that the command sets by a flag (``search_radius`` by ``--search-radius``: argparse's dest is the flag's
    name) is named by that flag."""
    if not isinstance(said, (MapvalError, Worded)):
        return said
    flags = {p: "--" + p.replace("_", "-") for p in said.parameters if args is not None and hasattr(args, p)}
    return said.worded(flags)


@contextlib.contextmanager
def _library_warnings(command: str) -> Iterator[None]:
    """While a command runs, the library's log records of WARNING and above are lines on stderr in its name."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter(f"{command}: warning: %(message)s"))
    logger = logging.getLogger("mapval_ros")
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False  # said once, not again by a handler on the root
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


if __name__ == "__main__":
    sys.exit(main())
