"""Writes the node's parameter table into docs/node.md from the parameter specs; ``--check`` only compares.

The table is not written by hand: names, ranges and descriptions are the specs in
``mapval_ros/runtime/settings.py`` and the defaults the shipped ``config/validator.yaml``,
the same source as ``mapval_validator --help`` and ``ros2 param describe``. Change a
parameter there, then run ``python docs/parameters.py``; ``test/test_docs.py`` runs
``--check`` and fails while the page and the specs differ.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from mapval_ros.runtime.settings import parameter_table

PAGE = Path(__file__).resolve().parent / "node.md"
BEGIN = "<!-- parameter table: written by `python docs/parameters.py` from mapval_ros/runtime/settings.py -->\n\n"
END = "\n<!-- end of the parameter table -->\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only: exit 1 with the difference when stale")
    args = parser.parse_args(argv)
    text = PAGE.read_text(encoding="utf-8")
    head, begin, rest = text.partition(BEGIN)
    old, end, tail = rest.partition(END)
    if not (begin and end):
        print(f"{PAGE}: no parameter table between the lines {BEGIN.strip()} and {END.strip()}", file=sys.stderr)
        return 2
    new = parameter_table()
    if old == new:
        return 0
    if args.check:
        sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), new.splitlines(True), "docs/node.md", "specs"))
        print("docs/node.md's parameter table differs from the specs; run: python docs/parameters.py", file=sys.stderr)
        return 1
    PAGE.write_text(head + BEGIN + new + END + tail, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
