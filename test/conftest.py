"""Shared test set-up.

Every ROS process started by the tests inherits these variables: Fast DDS must not
multicast off this machine, and rclpy must reject wrongly typed message fields
(without the check, an int diagnostic level serialises garbage silently). Each
pytest run also takes a ROS domain of its own, so a demo, a bench or another test
run on the same machine cannot publish into its probes (seen: a second replayer's
messages counted by the replay test).

Several tests stop a command with SIGINT, as a terminal's Ctrl-C does. A shell
starts a background job (``pytest ... &``, nohup) with SIGINT ignored, and an
ignored signal stays ignored across fork and exec: every command started would
then run through its Ctrl-C. The tests run with the disposition a terminal gives.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from _paths import SHARED_DATA

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``: real third-party material; tests that need it skip where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real test data not present at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def osm_dir(shared_data: Path) -> Path:
    path = shared_data / "osm"
    if not path.is_dir():
        pytest.skip(f"no OSM extracts at {path}")
    return path


@pytest.fixture(scope="session")
def cityscapes_dir(shared_data: Path) -> Path:
    path = shared_data / "cityscapes"
    if not path.is_dir():
        pytest.skip(f"no Cityscapes material at {path}")
    return path


@pytest.fixture(scope="session")
def lanelet2_library() -> None:
    """The lanelet2 package (the ``hdmap`` extra). Without it the Lanelet2 tests skip, except under CI (``CI`` set),
    where they fail: CI installs the extra, so a skip there would hide that the tests never ran."""
    try:
        import lanelet2  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but lanelet2 is not installed ({exc}); install the hdmap extra")
        pytest.skip(f"lanelet2 is not installed ({exc}): pip install -e '.[hdmap]'")


@pytest.fixture(scope="session")
def lanelet2_map(shared_data: Path, lanelet2_library: None) -> Path:
    """The Lanelet2 project's example map (Karlsruhe)."""
    path = shared_data / "lanelet2" / "mapping_example.osm"
    if not path.is_file():
        pytest.skip(f"no Lanelet2 map at {path}")
    return path
