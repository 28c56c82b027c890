"""A parameters file's relative roi.mask_file is read from the file's folder, whatever the node's working directory."""

from __future__ import annotations

from pathlib import Path

from mapval_ros.node.param_files import resolve_param_files


def test_a_relative_mask_file_is_made_absolute_right_after_its_params_file(tmp_path: Path) -> None:
    study = tmp_path / "study"
    study.mkdir()
    (study / "thresholds.yaml").write_text("mapval_validator:\n  ros__parameters:\n    roi: {mask_file: roi.png}\n")
    (tmp_path / "flat.yaml").write_text("/**:\n  ros__parameters:\n    roi.mask_file: masks/hood.png\n")
    (tmp_path / "absolute.yaml").write_text("mapval_validator:\n  ros__parameters:\n    roi: {mask_file: /m.png}\n")
    argv = ["node", "--ros-args", "--params-file", str(study / "thresholds.yaml"), "-p", "x:=1"]
    assert resolve_param_files(argv) == [
        "node",
        "--ros-args",
        "--params-file",
        str(study / "thresholds.yaml"),
        "-p",
        f"roi.mask_file:={study / 'roi.png'}",  # before the user's own -p, which still win
        "-p",
        "x:=1",
    ]
    flat = ["n", "--ros-args", "--params-file", str(tmp_path / "flat.yaml")]
    assert resolve_param_files(flat)[-1] == f"roi.mask_file:={tmp_path / 'masks' / 'hood.png'}"
    for untouched in (tmp_path / "absolute.yaml", tmp_path / "missing.yaml"):
        argv = ["n", "--ros-args", "--params-file", str(untouched)]
        assert resolve_param_files(argv) == argv  # an absolute path as it is; a missing file is ROS's to refuse
