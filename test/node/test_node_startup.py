"""Starting the node as users do: --help, unknown parameters and arguments refused with one line, exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from _node_probe import ros_env
from mapval_ros.node.usage import INPUTS
from mapval_ros.runtime.settings import SPECS, defaults

VALIDATOR = [sys.executable, "-m", "mapval_ros.node.main"]
NODE = [sys.executable, "-m", "mapval_ros", "node"]


def run(args: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, env=ros_env(), timeout=60, cwd=cwd)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_help_prints_parameters_with_defaults_and_ranges_and_topics_and_exits_0() -> None:
    proc = run([*VALIDATOR, "--help"])
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("usage: mapval_validator")
    values = defaults()
    for spec in SPECS:
        line = next((line for line in lines if line.split()[:1] == [spec.name]), None)
        assert line is not None, f"{spec.name} is not in --help"
        if spec.low is not None:
            assert f"{values[spec.name]}" in line and f"{spec.low:g} .. {spec.high:g}" in line, line
        for choice in spec.choices:
            assert choice in line, line
    assert any(line.split()[:1] == ["alarms.ios_warn"] and "[run time]" in line for line in lines)
    for name in (*INPUTS, "image", "image/compressed", "~/overlay", "/diagnostics"):
        assert any(line.split()[:1] == [name] for line in lines), f"topic {name} is not in --help"


def test_unknown_parameter_on_the_command_line_names_the_nearest_known_one() -> None:
    line = one_error_line(run([*NODE, "--ros-args", "-p", "alarms.ios_wran:=0.9"]))
    assert line == "mapval_validator: error: unknown parameter 'alarms.ios_wran'; did you mean alarms.ios_warn?"
    line = one_error_line(run([*VALIDATOR, "--ros-args", "-p", "colour_mode:=1"]))
    assert line == (
        "mapval_validator: error: unknown parameter 'colour_mode'; mapval_validator --help lists the parameters"
    )


def test_misspelt_key_in_a_parameters_file_is_refused(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("mapval_validator:\n  ros__parameters:\n    camera: {x: 1.7, pich: 0.04}\n")
    line = one_error_line(run([*NODE, "--params-file", str(params)], cwd=tmp_path))
    assert line == "mapval_validator: error: unknown parameter 'camera.pich'; did you mean camera.pitch?"
    assert sorted(tmp_path.iterdir()) == [params]


def test_parameters_of_other_nodes_and_of_ros_itself_are_accepted_up_to_the_map(tmp_path: Path) -> None:
    """A shared file's section of another node is not ours; use_sim_time is rclpy's own: the start goes on
    (here up to the missing map, the next check)."""
    params = tmp_path / "params.yaml"
    params.write_text(
        "other_node:\n  ros__parameters:\n    speed: 3\nmapval_validator:\n  ros__parameters:\n"
        "    use_sim_time: true\n    map_file: missing.osm\n"
    )
    line = one_error_line(run([*VALIDATOR, "--ros-args", "--params-file", str(params)], cwd=tmp_path))
    assert line == "mapval_validator: error: missing.osm: no such file"


@pytest.mark.parametrize("args", [["--map", "town.osm"], ["foo"]])
def test_arguments_outside_ros_args_are_refused(args: list[str]) -> None:
    line = one_error_line(run([*VALIDATOR, *args]))
    assert line == (
        f"mapval_validator: error: unrecognized arguments: {' '.join(args)} "
        "(ROS arguments go after --ros-args; see --help)"
    )
