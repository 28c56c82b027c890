"""The package is a proper ament_python package: colcon builds it and ``ros2 run``/``ros2 launch`` would find it.

No ``ros2`` CLI and no ``launch`` are installed here, so the tests check what they look up:
``lib/mapval_ros/<executable>`` in the install prefix, the ament index marker,
``share/mapval_ros/package.xml``, the configs, and the launch file with every
executable and file it names; ``package.xml`` lists what the code imports.
"""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import mapval_ros
from _paths import PROJECT_ROOT
from mapval_ros.node.usage import INPUTS as NODE_INPUTS
from mapval_ros.resources import config_path

#: Python modules with a rosdep key, by the key package.xml names them with.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "cv2": "python3-opencv",
    "shapely": "python3-shapely",
    "pyproj": "python3-pyproj",
    "yaml": "python3-yaml",
}
#: Modules without a rosdep key we can rely on, by their pip name: install_requires in setup.py (package.xml says
#: so in a comment), and what only the tests import, in the test extra.
PIP_ONLY = {
    "osmium": "osmium",
    "rosbags": "rosbags",
    "mcap": "mcap",
    "zstandard": "zstandard",
    "isal": "isal",
    "lz4": "lz4",
}
PIP_TEST_ONLY = {"mcap_ros2": "mcap-ros2-support", "hypothesis": "hypothesis"}
#: Optional modules, imported only where their feature is used, by their pip name and extra (package.xml says so).
PIP_EXTRA = {
    "lanelet2": ("lanelet2", "hdmap"),
    "matplotlib": ("matplotlib", "study"),
    "dask": ("dask", "study"),
    "distributed": ("distributed", "study"),
}


def imported_modules(paths) -> set[str]:
    """Top-level modules the files import (at module level or inside functions), not the standard library's."""
    found = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                found.add(node.module.split(".")[0])
    return {name for name in found if name not in sys.stdlib_module_names}


def bag_message_packages() -> set[str]:
    """Packages of the message types the converter writes: the replayer imports them to publish a bag."""
    from mapval_ros.bag import messages

    return {
        value.split("/")[0]
        for value in vars(messages).values()
        if isinstance(value, str) and re.fullmatch(r"\w+/msg/\w+", value)
    }


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(PROJECT_ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "mapval_ros"
    assert root.find("export/build_type").text == "ament_python"
    assert (PROJECT_ROOT / "resource" / "mapval_ros").is_file()


def test_package_xml_lists_what_the_code_imports():
    root = ET.parse(PROJECT_ROOT / "package.xml").getroot()
    depends = {e.text for e in root.findall("exec_depend")}
    code = imported_modules([*(PROJECT_ROOT / "mapval_ros").rglob("*.py"), *(PROJECT_ROOT / "launch").glob("*.py")])
    code -= {"mapval_ros"}
    assert set(PIP_ONLY) <= code, "a pip-only dependency is no longer used: drop it here and in setup.py"
    assert set(PIP_EXTRA) <= code, "an optional dependency is no longer used: drop it here and in setup.py"
    ros = code - set(ROSDEP_KEYS) - set(PIP_ONLY) - set(PIP_EXTRA)
    assert depends == ros | bag_message_packages() | {ROSDEP_KEYS[m] for m in code & set(ROSDEP_KEYS)}
    requires = importlib.metadata.requires("mapval_ros") or []
    required = {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in requires if "extra ==" not in r}
    for_tests = {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in requires if 'extra == "test"' in r}
    assert set(PIP_ONLY.values()) <= required and set(PIP_TEST_ONLY.values()) <= for_tests
    for name, extra in PIP_EXTRA.values():
        assert name not in required
        assert name in {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in requires if f'extra == "{extra}"' in r}
    tests = imported_modules([*(PROJECT_ROOT / "test").rglob("*.py")])
    tests -= {"mapval_ros", "pytest", "conftest", *(p.stem for p in (PROJECT_ROOT / "test").rglob("*.py"))}
    assert set(PIP_TEST_ONLY) <= tests and not set(PIP_TEST_ONLY) & code
    test_depends = {e.text for e in root.findall("test_depend")}
    assert tests - set(ROSDEP_KEYS) - set(PIP_ONLY) - set(PIP_TEST_ONLY) - set(PIP_EXTRA) <= depends | test_depends


def test_version_is_the_same_everywhere():
    root = ET.parse(PROJECT_ROOT / "package.xml").getroot()
    done = subprocess.run([sys.executable, "-m", "mapval_ros", "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stderr == ""
    assert done.stdout == f"mapval {root.findtext('version')}\n"
    assert importlib.metadata.version("mapval_ros") == root.findtext("version") == mapval_ros.__version__


def test_default_config_is_found_from_the_source_tree():
    for path in (PROJECT_ROOT / "config").glob("*.yaml"):
        assert config_path(path.name).read_bytes() == path.read_bytes()


def launch_calls(path: Path) -> dict[str, list[ast.Call]]:
    """The calls in a launch file, by the name of what is called."""
    calls: dict[str, list[ast.Call]] = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            calls.setdefault(node.func.id, []).append(node)
    return calls


def check_launch_file(path: Path, prefix: Path) -> None:
    """``path`` compiles and every executable and file it names is in the install ``prefix``."""
    compile(path.read_text(), str(path), "exec")
    calls = launch_calls(path)
    keywords = {
        k.arg: ast.literal_eval(k.value)
        for call in calls["Node"]
        for k in call.keywords
        if k.arg in ("package", "executable")
    }
    assert (prefix / "lib" / keywords["package"] / keywords["executable"]).is_file(), keywords
    for call in calls["PathJoinSubstitution"]:
        share, *parts = call.args[0].elts
        assert share.func.id == "FindPackageShare"
        package = ast.literal_eval(share.args[0])
        assert (prefix / "share" / package / Path(*map(ast.literal_eval, parts))).is_file()
    declared = {
        ast.literal_eval(call.args[0])
        for call in calls["DeclareLaunchArgument"]
        if isinstance(call.args[0], ast.Constant)
    }
    assert {"map_file", "params_file"} <= declared
    inputs = next(
        node.value
        for node in ast.parse(path.read_text()).body
        if isinstance(node, ast.Assign) and node.targets[0].id == "INPUTS"
    )
    assert {ast.literal_eval(key) for key in inputs.keys} == set(NODE_INPUTS), "the node's inputs"


@pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon is not installed")
@pytest.mark.parametrize("symlink", [False, True], ids=["install", "symlink-install"])
def test_colcon_builds_an_install_that_ros2_run_and_launch_can_use(tmp_path: Path, symlink: bool):
    workspace = tmp_path / "ws"
    source = workspace / "src" / "mapval_ros"
    shutil.copytree(
        PROJECT_ROOT,
        source,
        ignore=shutil.ignore_patterns(
            ".git",
            "build",
            "install",
            "log",
            "*.egg-info",
            "__pycache__",
            "bags",
            ".pytest_cache",
            ".mypy_cache",
            ".ruff_cache",
        ),
    )
    done = subprocess.run(
        ["colcon", "build", "--packages-select", "mapval_ros", *(["--symlink-install"] if symlink else [])],
        cwd=workspace,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    prefix = workspace / "install" / "mapval_ros"
    # ros2 run mapval_ros mapval_validator, and validator as before the rename
    for executable in ("mapval_validator", "validator", "mapval"):
        assert (prefix / "lib" / "mapval_ros" / executable).is_file(), f"ros2 run would not find {executable}"
    assert not (prefix / "bin").exists(), "nothing of ours on PATH in a ROS install"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "mapval_ros").is_file()
    assert (prefix / "share" / "mapval_ros" / "package.xml").is_file()
    for path in (PROJECT_ROOT / "config").glob("*.yaml"):
        assert (prefix / "share" / "mapval_ros" / "config" / path.name).is_file()
    launch = prefix / "share" / "mapval_ros" / "launch" / "validator.launch.py"
    assert launch.read_bytes() == (PROJECT_ROOT / "launch" / "validator.launch.py").read_bytes()
    check_launch_file(launch, prefix)
    # As a user runs it: the workspace's setup script sourced (for a symlink install it is what puts the
    # build directory on PYTHONPATH), then the executable ros2 run would start.
    helped = subprocess.run(
        [
            "bash",
            "-c",
            'source "$1" && exec "$2" --help',
            "-",
            str(workspace / "install" / "setup.bash"),
            str(prefix / "lib" / "mapval_ros" / "validator"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    assert helped.returncode == 0 and helped.stdout.startswith("usage: mapval_validator"), helped.stderr


def test_pip_puts_mapval_validator_on_path_and_no_bare_validator():
    """pip (wheel or editable) writes the console scripts from the entry points alone, into bin/."""
    scripts = {
        ep.name for ep in importlib.metadata.distribution("mapval_ros").entry_points if ep.group == "console_scripts"
    }
    assert scripts == {"mapval", "mapval_validator"}
    bin_dir = Path(sys.executable).parent
    assert (bin_dir / "mapval_validator").is_file() and not (bin_dir / "validator").exists()
