"""ament_python package set-up for mapval_ros.

The default configuration lives once, in ``config/``. A ROS install finds it in
``share/mapval_ros/config`` (data_files); a wheel carries a copy as package data
(``mapval_ros/config``, copied at build time) because pip installs do not place
data_files where code can find them; an editable install reads the source tree.

The node's executable is ``mapval_validator`` (a console script on every pip
user's PATH must say whose it is). ``ros2 run mapval_ros validator`` keeps
working: where setuptools itself writes the console scripts, into setup.cfg's
ROS script dir ``lib/mapval_ros`` (colcon's install and symlink install), a
copy named ``validator`` is written beside it. Wheels and pip's editable
installs take their scripts from the entry points alone, so no bare
``validator`` reaches a PATH.
"""

import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py
from setuptools.command.develop import develop
from setuptools.command.install_scripts import install_scripts

PACKAGE = "mapval_ros"
HERE = Path(__file__).resolve().parent
CONFIG_FILES = sorted(str(p.relative_to(HERE)) for p in (HERE / "config").iterdir() if p.suffix in (".yaml", ".xml"))


class BuildPyWithConfig(build_py):
    """Copy ``config/*.yaml`` and ``*.xml`` into the built package so wheels carry the defaults."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / PACKAGE / "config"
        target.mkdir(parents=True, exist_ok=True)
        for name in CONFIG_FILES:
            shutil.copy2(HERE / name, target / Path(name).name)


def _with_validator_alias(command: type) -> type:
    """``command`` that also writes the ``mapval_validator`` script as ``validator`` (see the module docstring)."""

    class WithValidatorAlias(command):
        def write_script(self, script_name: str, contents, *args, **kwargs) -> None:
            super().write_script(script_name, contents, *args, **kwargs)
            if script_name == "mapval_validator":
                super().write_script("validator", contents, *args, **kwargs)

    return WithValidatorAlias


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", CONFIG_FILES),
        (f"share/{PACKAGE}/launch", ["launch/validator.launch.py"]),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.24",
        "opencv-python-headless>=4.11",  # IMREAD_COLOR_RGB
        "shapely>=2.0",
        "pyproj>=3.4",
        "osmium>=3.6",
        "pyyaml>=6",
        "rosbags>=0.11",  # the Jazzy typestore: CDR, message definitions, type hashes
        "mcap>=1.1",  # its record API writes and reads the bags' .mcap files
        "zstandard>=0.19",  # MCAP chunk compression (what mcap itself uses)
        "lz4>=4",  # the other MCAP chunk compression, in bags recorded elsewhere
        "isal>=1.6",  # CRC-32 at memory speed for the bags' chunk and data CRCs
    ],
    extras_require={
        # Only for machines without a ROS 2 Jazzy install: the PyPI wheels of rclpy and messages.
        "ros": [
            "ros-jazzy-rclpy[fastrtps]",
            "ros-jazzy-common-interfaces",
            "ros-jazzy-diagnostic-msgs",
        ],
        # Lanelet2 HD maps as the road source (mapval_ros/map/lanelet_reader.py imports it when such a map is read).
        "hdmap": ["lanelet2>=1.2.3"],
        # mapval study: its figures (matplotlib, Agg; also validate --bag --timeline) and --executor dask (a Dask
        # distributed cluster, started with dask.config's settings).
        "study": ["matplotlib>=3.7", "dask>=2023.1", "distributed>=2023.1"],
        # mcap_ros2 decodes the converter's bags independently of rosbags in the tests.
        "test": ["pytest>=7", "hypothesis>=6", "colcon-common-extensions", "colcon-ros", "mcap-ros2-support>=0.5"],
        # .ci/run's linter and type checker (configured in pyproject.toml), pinned: a new release brings new findings.
        "lint": ["ruff==0.17.7", "mypy==2.4.1", "types-PyYAML==6.0.12.20261206"],
    },
    zip_safe=False,
    maintainer="mapval_ros maintainers",
    maintainer_email="mapval@example.org",
    description="Street-map based validation of semantic segmentation, online as a ROS 2 node.",
    license="Apache-2.0",
    cmdclass={
        "build_py": BuildPyWithConfig,
        "install_scripts": _with_validator_alias(install_scripts),
        "develop": _with_validator_alias(develop),
    },
    entry_points={
        "console_scripts": [
            "mapval = mapval_ros.cli:main",
            "mapval_validator = mapval_ros.node.main:main",
        ],
    },
)
