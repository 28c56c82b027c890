"""Where the default configuration files are, however the package was installed.

One copy lives in the source tree's ``config/``. A ROS install (colcon) puts it
in ``share/mapval_ros/config``; a wheel carries it as package data in
``mapval_ros/config``; an editable install reads the source tree itself.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import ConfigError

_PACKAGE_DIR = Path(__file__).resolve().parent


def _candidates(name: str) -> list[Path]:
    found = [_PACKAGE_DIR / "config" / name, _PACKAGE_DIR.parent / "config" / name]
    share = Path(sys.prefix) / "share" / "mapval_ros" / "config" / name
    found.append(share)
    try:
        from ament_index_python.packages import get_package_share_directory

        found.append(Path(get_package_share_directory("mapval_ros")) / "config" / name)
    except Exception:  # noqa: BLE001 - no ament index, or the package is not registered there
        pass
    return found


def config_path(name: str) -> Path:
    """The path of the default config file ``name`` (e.g. ``validator.yaml``)."""
    for path in _candidates(name):
        if path.is_file():
            return path
    raise ConfigError(f"default config {name!r} not found (looked in {', '.join(map(str, _candidates(name)))})")
