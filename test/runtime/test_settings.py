"""Validator node parameters: the shipped YAML is complete and valid; bad values are rejected with a reason."""

from __future__ import annotations

import math

import pytest
import yaml

from mapval_ros.errors import ConfigError
from mapval_ros.resources import config_path
from mapval_ros.runtime.settings import SPEC_BY_NAME, Settings, check_value, defaults
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION


def test_default_file_names_every_parameter_once_and_is_valid() -> None:
    values = defaults()
    assert set(values) == set(SPEC_BY_NAME)
    settings = Settings.from_values(values)
    assert settings["label_encoding"] == "labelIds"
    # the extrinsic parameter names the converter's mapval_params.yaml uses
    assert set(settings.camera_extrinsic()) == {"x", "y", "z", "roll", "pitch", "yaw"}
    assert settings.view_radius_m == pytest.approx(math.hypot(40.0, 18.0))
    tree = yaml.safe_load(config_path("validator.yaml").read_text())
    assert list(tree) == ["mapval_validator"]


def test_default_camera_is_the_example_calibration() -> None:
    """The docs call the camera.* defaults the Cityscapes example calibration: the shipped file and the code agree."""
    extrinsic = {k: v for k, v in EXAMPLE_CALIBRATION["extrinsic"].items() if k != "baseline"}
    assert Settings.from_values(defaults()).camera_extrinsic() == extrinsic


@pytest.mark.parametrize(
    "name, value, reason",
    [
        ("alarms.ios_warn", 1.5, "alarms.ios_warn must be in [0, 1], got 1.5"),
        ("camera.z", math.nan, "camera.z must be a finite number"),
        ("label_encoding", "rgb", "label_encoding must be one of labelIds, trainIds, color, got 'rgb'"),
        ("qos.reliability", "sometimes", "qos.reliability must be one of reliable, best_effort"),
        ("max_pose_age", 0.0, "max_pose_age must be in [0.001, 10]"),
        ("alarms.raise_k", True, "alarms.raise_k must be a finite number"),
    ],
)
def test_single_values_rejected_with_reason(name: str, value, reason: str) -> None:
    assert check_value(name, value).startswith(reason)


@pytest.mark.parametrize(
    "changes, reason",
    [
        ({"alarms.ios_error": 0.9}, "error threshold 0.9 is above warn threshold 0.85"),
        ({"alarms.raise_k": 6}, "need 1 <= raise_k <= window_n"),
        ({"roi.top": 0.6, "roi.bottom": 0.5}, "roi.top (0.6) must be below roi.bottom (0.5)"),
        ({"tile_radius_m": 150.0}, "tile_radius_m (150) must exceed the view radius"),
    ],
)
def test_relations_between_values_are_checked(changes: dict, reason: str) -> None:
    with pytest.raises(ConfigError, match=reason.replace("(", r"\(").replace(")", r"\)")):
        Settings.from_values({**defaults(), **changes})
