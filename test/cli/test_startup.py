"""``mapval --help`` and ``mapval <command> --help`` import only the parser's light modules.

Every command pays what building the parser imports, so the heavy libraries
(OpenCV, osmium, shapely, pyproj, rosbags with its typestore, mcap, rclpy,
matplotlib) belong inside the commands' ``run()``. Each help is asked of a real
``python -X importtime -m mapval_ros`` process, whose stderr lists every module it
imported; the time itself is measured by bench, not here.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

from mapval_ros.cli import build_parser

HEAVY = {"cv2", "osmium", "shapely", "pyproj", "rosbags", "mcap", "rclpy", "matplotlib"}


def imported_modules(stderr: str) -> set[str]:
    """The modules named in ``-X importtime`` lines (``import time: self | cumulative | name``)."""
    return {
        line.rsplit("|", 1)[1].strip()
        for line in stderr.splitlines()
        if line.startswith("import time:") and line.count("|") == 2
    }


def help_argvs() -> list[list[str]]:
    """``--help`` alone and after every command and sub-action the parser has."""
    argvs = [[]]
    pending = [([], build_parser())]
    while pending:
        prefix, parser = pending.pop()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    argvs.append([*prefix, name])
                    pending.append(([*prefix, name], sub))
    return [[*argv, "--help"] for argv in argvs]


def test_help_imports_nothing_heavy() -> None:
    argvs = help_argvs()
    assert ["validate", "--help"] in argvs and ["map", "render", "--help"] in argvs
    procs = [
        (
            argv,
            subprocess.Popen(
                [sys.executable, "-X", "importtime", "-m", "mapval_ros", *argv],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            ),
        )
        for argv in argvs
    ]
    heavy = {}
    for argv, proc in procs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, (argv, err[-2000:])
        assert "usage: mapval" in out
        modules = imported_modules(err)
        assert "mapval_ros.cli" in modules  # the listing is there to be read
        found = sorted(m for m in modules if m.split(".")[0] in HEAVY)
        if found:
            heavy[" ".join(argv)] = found
    assert heavy == {}


def test_importtime_listing_names_a_heavy_import() -> None:
    """The check above can fail: a command that does import OpenCV is seen doing so."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import cv2"], capture_output=True, text=True, timeout=120
    )
    assert "cv2" in imported_modules(proc.stderr)
