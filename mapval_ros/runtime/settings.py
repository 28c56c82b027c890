"""The validator node's parameters: names, ranges, defaults (from ``config/validator.yaml``) and checks.

ROS-free, so the checks are tested without a node. The defaults are read from
the shipped ``validator.yaml``, the one place they are written, so a node
started without a parameters file and one started with the default file agree.
Every value a user can set is checked here once: ranges per parameter (also
given to ROS as descriptor ranges, so ``ros2 param describe`` shows them) and
the relations between parameters (error ≤ warn threshold, raise_k ≤ window_n).
A parameter the node does not declare (a typo on the command line or in a
file) is an error too: ROS would keep it silently and the node would run with
the default the user meant to change.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import yaml

from ..errors import ConfigError
from ..map import MAP_FORMATS
from ..resources import config_path
from ..validation.camera import MOUNT_LIMITS
from ..validation.labels import LABEL_ENCODINGS, OCCLUDER_SETS
from .alarms import Debounce, MetricAlarm, default_alarms
from .pose_buffer import PoseRules

NODE_NAME = "mapval_validator"
RELIABILITIES = ("reliable", "best_effort")
CORRECTIONS = ("none", "self")
#: image_transport's names for the two ways a camera image can come (its parameter is also image_transport).
IMAGE_TRANSPORTS = ("raw", "compressed")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its description, and a numeric range or a set of choices."""

    name: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    runtime: bool = False


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("map_file", "road map: .osm, .osm.pbf, a Lanelet2 .osm or a road index; empty = no map"),
    ParamSpec(
        "map_format", "how map_file is read: auto (recognised from its content), osm or lanelet2", choices=MAP_FORMATS
    ),
    ParamSpec("label_encoding", "how the segmentation encodes labels", choices=LABEL_ENCODINGS, runtime=True),
    ParamSpec(
        "occluders", "labels that hide the ground behind them", choices=tuple(sorted(OCCLUDER_SETS)), runtime=True
    ),
    ParamSpec(
        "edge_tolerance",
        "map-edge tolerance, m: FP within it of the map's road and FN within it of the map's road edge are not "
        "counted (0 = the paper's metrics; an error narrower than it along a road edge is not seen)",
        0.0,
        5.0,
        runtime=True,
    ),
    ParamSpec(
        "coverage_radius_m",
        "a frame whose fix has no map road centreline within this, m, is not judged (a road the map lacks)",
        1.0,
        50.0,
        runtime=True,
    ),
    *(
        ParamSpec(f"camera.{name}", description, *MOUNT_LIMITS[name], runtime=True)
        for name, description in (
            ("x", "camera position forward of the rear axle, m (Cityscapes vehicle frame)"),
            ("y", "camera position to the left, m"),
            ("z", "camera height above the ground, m"),
            ("roll", "camera roll, rad"),
            ("pitch", "camera pitch (positive looks down), rad"),
            ("yaw", "camera yaw (positive looks left), rad"),
        )
    ),
    ParamSpec("bev.x_min", "near edge of the bird's-eye view, m ahead", 0.0, 200.0),
    ParamSpec("bev.x_max", "far edge of the bird's-eye view, m ahead", 0.5, 200.0),
    ParamSpec("bev.half_width", "half width of the bird's-eye view, m", 0.5, 100.0),
    ParamSpec("bev.cell", "bird's-eye-view cell size, m", 0.02, 5.0),
    ParamSpec("roi.top", "region of interest: first row, fraction of the mask height", 0.0, 1.0),
    ParamSpec("roi.bottom", "region of interest: end row, fraction of the mask height", 0.0, 1.0),
    ParamSpec("roi.mask_file", "region of interest mask image (non-zero = inside); empty = none"),
    ParamSpec(
        "max_pose_age", "largest stamp difference between a frame and its fix/heading, s", 0.001, 10.0, runtime=True
    ),
    ParamSpec(
        "max_nearest_age",
        "a single fix/heading serves a frame only this close in stamp, s (below the frame interval)",
        0.0,
        10.0,
        runtime=True,
    ),
    ParamSpec(
        "pose_wait_s",
        "a frame waits this long (s) for the fix/heading after its stamp still on the way",
        0.0,
        1.0,
        runtime=True,
    ),
    ParamSpec(
        "max_speed_mps", "two fixes implying a faster motion (m/s) are not one trajectory", 1.0, 1000.0, runtime=True
    ),
    ParamSpec(
        "max_yaw_rate", "two headings implying a faster turn (rad/s) are not one trajectory", 0.1, 100.0, runtime=True
    ),
    ParamSpec(
        "tile_radius_m",
        "how far around a grid cell without a road in view the map is searched for one, m",
        100.0,
        20000.0,
    ),
    ParamSpec("tile_prefetch_m", "cut the tiles of the grid cells a drive reaches within this far, m", 0.0, 10000.0),
    ParamSpec(
        "tile_wait_s",
        "a frame waits at most this long (s) for the map to open or its tile to be cut",
        0.0,
        60.0,
        runtime=True,
    ),
    *(
        ParamSpec(
            f"alarms.{metric}_{level}", f"{label} {level} threshold (a frame below it is bad)", 0.0, 1.0, runtime=True
        )
        for metric, label in (("ios", "IoS"), ("iom", "IoM"), ("dice", "dice"))
        for level in ("warn", "error")
    ),
    ParamSpec(
        "alarms.raise_k", "raise an alarm when this many of the last window_n frames are bad", 1, 1000, runtime=True
    ),
    ParamSpec("alarms.window_n", "frames in the raise window", 1, 1000, runtime=True),
    ParamSpec("alarms.clear_m", "clear an alarm after this many consecutive good frames", 1, 1000, runtime=True),
    ParamSpec("stale_timeout_s", "an input silent this long (s) is stale", 0.1, 600.0, runtime=True),
    ParamSpec("publish_overlay", "publish ~/overlay (BEV overlay, rgb8)", runtime=True),
    ParamSpec("publish_camera_overlay", "publish ~/overlay_camera (camera-view overlay, rgb8)", runtime=True),
    ParamSpec(
        "overlay_max_hz",
        "draw and publish the overlays for at most this many frames a second (0 = every frame)",
        0.0,
        100.0,
        runtime=True,
    ),
    ParamSpec("camera_image", "subscribe to 'image' (the camera image, same stamps) and draw the camera overlay on it"),
    ParamSpec(
        "image_transport",
        "how the camera image comes: raw ('image', sensor_msgs/Image) or compressed "
        "('image/compressed', sensor_msgs/CompressedImage, PNG or JPEG)",
        choices=IMAGE_TRANSPORTS,
    ),
    ParamSpec("frame_queue", "frames waiting for the worker; when full the oldest is dropped (1 = latest only)", 1, 10),
    ParamSpec(
        "correction",
        "localization correction: none, or self (dense search on the incoming segmentation, "
        "smoothed over time; biases the validation, see docs/localization.md)",
        choices=CORRECTIONS,
        runtime=True,
    ),
    ParamSpec(
        "correction_radius_m",
        "search radius of the self-correction around the tracked pose, m",
        1.0,
        50.0,
        runtime=True,
    ),
    ParamSpec("qos.reliability", "subscription reliability", choices=RELIABILITIES),
    ParamSpec("qos.depth", "subscription queue depth", 1, 100),
)
SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


def flatten_parameters(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, f"{name}."))
        else:
            flat[name] = value
    return flat


@lru_cache(maxsize=1)
def defaults() -> dict[str, Any]:
    """The documented defaults, flattened (``camera.x``), from the shipped ``validator.yaml``."""
    path = config_path("validator.yaml")
    try:
        tree = yaml.safe_load(path.read_text())[NODE_NAME]["ros__parameters"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: not a {NODE_NAME} parameters file ({exc})") from exc
    values = flatten_parameters(tree)
    if set(values) != set(SPEC_BY_NAME):
        missing, extra = set(SPEC_BY_NAME) - set(values), set(values) - set(SPEC_BY_NAME)
        raise ConfigError(
            f"{path}: parameters differ from the node's (missing {sorted(missing)}, extra {sorted(extra)})"
        )
    return values


def unknown_parameter(name: str, known: Iterable[str]) -> str:
    """The reason a parameter given to the node is not one of ``known``, naming the nearest known one."""
    nearest = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    hint = f"did you mean {nearest[0]}?" if nearest else f"{NODE_NAME} --help lists the parameters"
    return f"unknown parameter {name!r}; {hint}"


def _shown(value: Any) -> str:
    """A default as a parameters file writes it: ``""`` for the empty string, booleans in lower case."""
    return f'"{value}"' if value == "" else str(value).lower() if isinstance(value, bool) else str(value)


def _allowed(spec: ParamSpec, bar: str) -> str:
    """The choices joined by ``bar``, or the numeric range, or "" for a free string or a boolean."""
    if spec.choices:
        return bar.join(spec.choices)
    return f"{spec.low:g} .. {spec.high:g}" if spec.low is not None else ""


def parameter_lines() -> list[str]:
    """One line per parameter for ``--help``: name, default, range or choices, whether it can change at run time."""
    values = defaults()
    lines = []
    for spec in SPECS:
        runtime = " [run time]" if spec.runtime else ""
        shown, allowed = _shown(values[spec.name]), _allowed(spec, " | ")
        lines.append(f"  {spec.name:<24} {shown:<10} {allowed:<22} {spec.description}{runtime}")
    return lines


def parameter_table() -> str:
    """The parameters as a markdown table: docs/node.md holds it, rewritten by ``python docs/parameters.py``."""
    values = defaults()
    rows = ["| parameter | default | range / choices | run time | meaning |", "|---|---|---|---|---|"]
    for spec in SPECS:
        runtime = "yes" if spec.runtime else ""
        shown, allowed = _shown(values[spec.name]), _allowed(spec, " \\| ")
        rows.append(f"| `{spec.name}` | `{shown}` | {allowed} | {runtime} | {spec.description} |")
    return "\n".join(rows) + "\n"


def check_value(name: str, value: Any) -> str:
    """ "" when ``value`` is acceptable for parameter ``name``, else the reason."""
    spec = SPEC_BY_NAME.get(name)
    if spec is None:
        return f"unknown parameter {name!r}"
    if spec.choices and value not in spec.choices:
        return f"{name} must be one of {', '.join(spec.choices)}, got {value!r}"
    if spec.low is not None and spec.high is not None:  # a numeric parameter has both bounds
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} must be a finite number, got {value!r}"
        if not spec.low <= value <= spec.high:
            return f"{name} must be in [{spec.low:g}, {spec.high:g}], got {value!r}"
    return ""


@dataclass(frozen=True)
class Settings:
    """A consistent snapshot of all parameters, replaced as a whole when parameters change."""

    values: dict[str, Any]
    alarms: tuple[MetricAlarm, ...]
    debounce: Debounce

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> Settings:
        """Checks every value and the relations between them; raises ConfigError with the reason."""
        for name, value in values.items():
            reason = check_value(name, value)
            if reason:
                raise ConfigError(reason)
        v = values
        try:
            alarms = default_alarms(
                ios=(v["alarms.ios_warn"], v["alarms.ios_error"]),
                iom=(v["alarms.iom_warn"], v["alarms.iom_error"]),
                dice=(v["alarms.dice_warn"], v["alarms.dice_error"]),
            )
            debounce = Debounce(int(v["alarms.raise_k"]), int(v["alarms.window_n"]), int(v["alarms.clear_m"]))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        if v["roi.top"] >= v["roi.bottom"]:
            raise ConfigError(f"roi.top ({v['roi.top']}) must be below roi.bottom ({v['roi.bottom']})")
        if v["bev.x_min"] >= v["bev.x_max"]:
            raise ConfigError(f"bev.x_min ({v['bev.x_min']}) must be less than bev.x_max ({v['bev.x_max']})")
        if v["max_nearest_age"] > v["max_pose_age"]:
            raise ConfigError(
                f"max_nearest_age ({v['max_nearest_age']:g}) must not exceed max_pose_age ({v['max_pose_age']:g})"
            )
        view = math.hypot(v["bev.x_max"], v["bev.half_width"])
        if v["tile_radius_m"] <= view + v["tile_prefetch_m"]:
            raise ConfigError(
                f"tile_radius_m ({v['tile_radius_m']:g}) must exceed the view radius ({view:.1f} m) "
                f"plus tile_prefetch_m ({v['tile_prefetch_m']:g})"
            )
        return cls(dict(values), alarms, debounce)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    @property
    def view_radius_m(self) -> float:
        """How far from the vehicle the bird's-eye view reaches: the tile must cover this circle."""
        return math.hypot(self.values["bev.x_max"], self.values["bev.half_width"])

    @property
    def tile_reach_m(self) -> float:
        """How far around the vehicle its tile must hold roads: the view, and beyond it the self-correction's
        search at its widest (``correction`` and its radius can change while the node runs), which also holds the
        roads within ``coverage_radius_m`` of it (no wider than that search)."""
        widest = SPEC_BY_NAME["correction_radius_m"].high
        assert widest is not None
        return self.view_radius_m + widest

    def pose_rules(self) -> PoseRules:
        v = self.values
        return PoseRules(v["max_pose_age"], v["max_nearest_age"], v["max_speed_mps"], v["max_yaw_rate"])

    def camera_extrinsic(self) -> dict[str, float]:
        return {k: float(self.values[f"camera.{k}"]) for k in ("x", "y", "z", "roll", "pitch", "yaw")}
