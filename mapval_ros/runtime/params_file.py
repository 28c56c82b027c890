"""The node's settings from ROS 2 parameters files, read without ROS, for ``mapval validate --bag``.

A parameters file holds a section per node (``mapval_validator:``, ``/mapval_validator:``
or rcl's wildcard ``/**:``), each with ``ros__parameters``; files given later override
earlier ones, as for ``--ros-args --params-file``. A study's ``thresholds.yaml`` and a
converted bag's ``mapval_params.yaml`` are such files. As in the node, a parameter the
node does not have is an error naming the nearest one it has, and every value is
checked (:meth:`~mapval_ros.runtime.settings.Settings.from_values`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError
from .settings import NODE_NAME, SPEC_BY_NAME, Settings, defaults, flatten_parameters, unknown_parameter

#: The section names rcl reads for a node named ``mapval_validator`` (wildcard first, so the node's own wins).
SECTIONS = ("/**", NODE_NAME, f"/{NODE_NAME}")


def read_params_file(path: Path) -> dict[str, Any]:
    """The node's parameters in one file, flattened (``camera.x``); ConfigError naming the file and the problem."""
    try:
        tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"--params-file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"--params-file {path}: not YAML ({' '.join(str(exc).split())[:160]})") from None
    values: dict[str, Any] = {}
    sections = [tree.get(name) for name in SECTIONS] if isinstance(tree, dict) else []
    found = [section["ros__parameters"] for section in sections if isinstance(section, dict)]
    if not found or not all(isinstance(params, dict) for params in found):
        raise ConfigError(f"--params-file {path}: no {NODE_NAME} section with ros__parameters")
    for params in found:
        values.update(flatten_parameters(params))
    for name in values:
        if name not in SPEC_BY_NAME:
            raise ConfigError(f"--params-file {path}: {unknown_parameter(name, SPEC_BY_NAME)}")
    return values


def settings_from_files(paths: Sequence[Path], overrides: dict[str, Any] | None = None) -> Settings:
    """The defaults, then each file in order, then ``overrides``; checked as the node checks them."""
    values = dict(defaults())
    for path in paths:
        values.update(read_params_file(path))
    values.update(overrides or {})
    for name, value in values.items():  # YAML writes 2 for 2.0; a double parameter takes it as the number it is
        if isinstance(defaults()[name], float) and isinstance(value, int) and not isinstance(value, bool):
            values[name] = float(value)
    return Settings.from_values(values)
