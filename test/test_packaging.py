"""The package is a proper ament_python package: colcon builds it and ``ros2 run`` would find its executables.

No ``ros2`` CLI is installed here, so the test checks what ``ros2 run mapval_ros validator``
looks up: ``lib/mapval_ros/validator`` in the install prefix, the ament index marker,
``share/mapval_ros/package.xml`` and the default config.
"""
from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import PROJECT_ROOT

from mapval_ros.resources import config_path


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(PROJECT_ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "mapval_ros"
    assert root.find("export/build_type").text == "ament_python"
    depends = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "diagnostic_msgs"} <= depends
    assert (PROJECT_ROOT / "resource" / "mapval_ros").is_file()


def test_default_config_is_found_from_the_source_tree():
    for path in (PROJECT_ROOT / "config").glob("*.yaml"):
        assert config_path(path.name).read_bytes() == path.read_bytes()


@pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon is not installed")
def test_colcon_builds_an_install_that_ros2_run_can_use(tmp_path: Path):
    workspace = tmp_path / "ws"
    source = workspace / "src" / "mapval_ros"
    shutil.copytree(
        PROJECT_ROOT, source,
        ignore=shutil.ignore_patterns(".git", "build", "install", "log", "*.egg-info", "__pycache__", "bags", ".pytest_cache"),
    )
    done = subprocess.run(
        ["colcon", "build", "--packages-select", "mapval_ros"],
        cwd=workspace, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    prefix = workspace / "install" / "mapval_ros"
    for executable in ("validator", "mapval"):
        assert (prefix / "lib" / "mapval_ros" / executable).is_file(), f"ros2 run would not find {executable}"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "mapval_ros").is_file()
    assert (prefix / "share" / "mapval_ros" / "package.xml").is_file()
    for path in (PROJECT_ROOT / "config").glob("*.yaml"):
        assert (prefix / "share" / "mapval_ros" / "config" / path.name).is_file()
