"""``RoadConfig``: which OSM ways and Lanelet2 lanelets count as road, and the width table, from ``config/roads.yaml``.

The defaults live in the YAML file only (one place); this module checks that a
configuration is complete and sane, so a typo fails at load and not as a wrong map.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError
from ..resources import config_path

_KEYS = (
    "road_classes",
    "lanelet_subtypes",
    "tunnel_values_kept",
    "skip_negative_layer",
    "implied_oneway",
    "lane_width_m",
    "width_range_m",
    "max_lanes",
    "default_width_m",
)


@dataclass(frozen=True)
class RoadConfig:
    """What counts as road and how wide it is; see ``config/roads.yaml`` for the meaning of each field."""

    road_classes: tuple[str, ...]
    lanelet_subtypes: tuple[str, ...]
    tunnel_values_kept: tuple[str, ...]
    skip_negative_layer: bool
    implied_oneway: tuple[str, ...]
    lane_width_m: float
    width_range_m: tuple[float, float]
    max_lanes: int
    default_width_m: Mapping[str, tuple[float, float]]

    @classmethod
    def default(cls) -> RoadConfig:
        return cls.load(config_path("roads.yaml"))

    @classmethod
    def load(cls, path: str | Path) -> RoadConfig:
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read road config {path}: {exc}") from exc
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "road config") -> RoadConfig:
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: expected a mapping with keys {', '.join(_KEYS)}")
        missing = [k for k in _KEYS if k not in data]
        unknown = sorted(set(data) - set(_KEYS))
        if missing or unknown:
            raise ConfigError(f"{source}: missing keys {missing}, unknown keys {unknown}")
        classes = _names(data, "road_classes", source)
        subtypes = _names(data, "lanelet_subtypes", source)
        try:
            lo, hi = (float(v) for v in data["width_range_m"])
            lane = float(data["lane_width_m"])
            max_lanes = int(data["max_lanes"])
            table = {str(k): (float(v[0]), float(v[1])) for k, v in dict(data["default_width_m"]).items()}
        except (TypeError, ValueError, IndexError, KeyError) as exc:
            raise ConfigError(f"{source}: malformed number: {exc}") from exc
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ConfigError(f"{source}: width_range_m must be 0 < min < max, got {lo}, {hi}")
        if not lo <= lane <= hi:
            raise ConfigError(f"{source}: lane_width_m {lane} outside width_range_m")
        if max_lanes < 1:
            raise ConfigError(f"{source}: max_lanes must be at least 1")
        no_default = [c for c in classes if c not in table]
        if no_default:
            raise ConfigError(f"{source}: default_width_m has no entry for {no_default}")
        bad = {c: w for c, w in table.items() if not all(lo <= x <= hi for x in w)}
        if bad:
            raise ConfigError(f"{source}: default widths outside width_range_m: {bad}")
        return cls(
            road_classes=classes,
            lanelet_subtypes=subtypes,
            tunnel_values_kept=tuple(str(v) for v in data["tunnel_values_kept"]),
            skip_negative_layer=bool(data["skip_negative_layer"]),
            implied_oneway=tuple(str(v) for v in data["implied_oneway"]),
            lane_width_m=lane,
            width_range_m=(lo, hi),
            max_lanes=max_lanes,
            default_width_m={c: table[c] for c in classes},
        )

    def to_json(self) -> str:
        """A canonical text form: the road index stores it to know which configuration built it."""
        return json.dumps(asdict(self), sort_keys=True)


def _names(data: Mapping[str, Any], key: str, source: str) -> tuple[str, ...]:
    """A non-empty list of distinct names (road classes, lanelet subtypes)."""
    value = data[key]
    names = tuple(str(c) for c in value) if isinstance(value, (list, tuple)) else ()
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"{source}: {key} must be a non-empty list without repeats")
    return names
