"""The Cityscapes vehicle JSON (GNSS fix, compass heading, odometry), each field checked for what it can be.

A corrupted file must not become a plausible pose: a field that no receiver or
car can produce is a :class:`~mapval_ros.errors.DatasetError` with the reason.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import DatasetError
from ..geo import GeoPose

#: Bounds of the fields the validation carries but does not use. Cityscapes documents no units,
#: so each bound is beyond any car in either reading (speed in m/s or km/h, yaw rate in rad/s or
#: °/s); outside air temperature within Earth's records (°C).
_CARRIED_LIMITS = {"speed": 400.0, "yaw_rate": 360.0}
_TEMPERATURE_C = (-90.0, 60.0)

#: Vehicle JSON fields in the order and spelling of Cityscapes, with the VehicleState attribute each fills.
VEHICLE_FIELDS = (
    ("gpsHeading", "heading_deg"),
    ("gpsLatitude", "lat"),
    ("gpsLongitude", "lon"),
    ("outsideTemperature", "outside_temperature"),
    ("speed", "speed"),
    ("yawRate", "yaw_rate"),
)
_JSON_KEY = {attr: key for key, attr in VEHICLE_FIELDS}


@dataclass(frozen=True)
class VehicleState:
    """A Cityscapes vehicle JSON: GNSS fix, compass heading (degrees clockwise from north) and odometry.

    Cityscapes documents no units; ``speed`` is taken as m/s and ``yaw_rate`` as
    rad/s, ``outside_temperature`` as °C. They are carried, not used, by the validation.
    """

    lat: float
    lon: float
    heading_deg: float
    speed: float
    yaw_rate: float
    outside_temperature: float

    @property
    def pose(self) -> GeoPose:
        """The map pose; the heading convention lives in :meth:`GeoPose.from_compass`."""
        return GeoPose.from_compass(self.lat, self.lon, self.heading_deg)

    def to_json_dict(self) -> dict[str, float]:
        """The fields as Cityscapes ships them (``gpsHeading``, ``gpsLatitude``, ...)."""
        return {key: float(getattr(self, attr)) for key, attr in VEHICLE_FIELDS}


def read_vehicle(path: str | Path) -> VehicleState:
    """A Cityscapes ``*_vehicle.json``, each field checked for what it can be.

    A missing file, bad JSON or a missing, non-finite or impossible field is a
    DatasetError: a compass heading outside [0, 360) degrees; a position off the
    globe or at exactly 0, 0 (what a receiver without a fix writes); a speed, yaw
    rate or temperature no car sees.
    """
    path = Path(path)
    data = _read_json(path)
    values: dict[str, float] = {}
    for key, attr in VEHICLE_FIELDS:
        if key not in data:
            raise DatasetError(f"{path}: vehicle JSON has no {key!r}")
        raw = data[key]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):  # Cityscapes writes numbers, never text
            raise DatasetError(f"{path}: {key} is not a number: {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise DatasetError(f"{path}: {key} is not finite: {value}")
        values[attr] = value
    if not (-90.0 <= values["lat"] <= 90.0 and -180.0 <= values["lon"] <= 180.0):
        raise DatasetError(f"{path}: GPS position out of range: {values['lat']}, {values['lon']}")
    if values["lat"] == 0.0 and values["lon"] == 0.0:
        raise DatasetError(f"{path}: GPS position is 0, 0 (a receiver without a fix writes this)")
    if not 0.0 <= values["heading_deg"] < 360.0:
        raise DatasetError(f"{path}: gpsHeading {values['heading_deg']:g} is not a compass heading in [0, 360) degrees")
    for attr, bound in _CARRIED_LIMITS.items():
        if abs(values[attr]) > bound:
            raise DatasetError(f"{path}: {_JSON_KEY[attr]} {values[attr]:g} is beyond any car (|value| ≤ {bound:g})")
    lo, hi = _TEMPERATURE_C
    if not lo <= values["outside_temperature"] <= hi:
        raise DatasetError(f"{path}: outsideTemperature {values['outside_temperature']:g} °C is outside {lo:g}..{hi:g}")
    return VehicleState(**values)


def write_vehicle(path: str | Path, state: VehicleState) -> None:
    """Write ``state`` as Cityscapes does: the six fields, sorted, indented by four spaces."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(state.to_json_dict(), indent=4, sort_keys=True) + "\n")


def _read_json(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not a JSON text (byte {exc.start} is not UTF-8)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data
