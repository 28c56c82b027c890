"""How a subcommand joins ``mapval``: its parser under the given subparsers, with its ``run`` as ``func``.

:func:`mapval_ros.cli.main` calls ``args.func(args)`` on the parsed command line; every parser that ends a
command line must set it, and this is the one place that does.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: What a subcommand runs: the parsed arguments in, the exit status out.
Run = Callable[[argparse.Namespace], int]


def add_command(
    subparsers: argparse._SubParsersAction,
    name: str,
    run: Run,
    *,
    help: str,
    description: str | None = None,
) -> argparse.ArgumentParser:
    """A parser for ``name`` whose parsed arguments go to ``run``; ``help`` in the list of commands,
    ``description`` atop its own ``--help``."""
    parser: argparse.ArgumentParser = subparsers.add_parser(name, help=help, description=description)
    parser.set_defaults(func=run)
    return parser
