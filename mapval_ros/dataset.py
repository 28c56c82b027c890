"""The Cityscapes dataset layout: frames, their files, vehicle JSON and prediction folders.

Real Cityscapes and the generated scenes (``mapval synth``) share this one reader,
so its conventions are Cityscapes' exactly::

    ROOT/leftImg8bit/<split>/<city>/<city>_<seq>_<frame>_leftImg8bit.png
    ROOT/gtFine/<split>/<city>/<city>_<seq>_<frame>_gtFine_labelIds.png
    ROOT/camera/<split>/<city>/<city>_<seq>_<frame>_camera.json
    ROOT/vehicle/<split>/<city>/<city>_<seq>_<frame>_vehicle.json

A frame is known when any of these files exists; the paths of the missing ones
are ``None``, so a caller decides what it needs (a ground-truth run needs the
labels, a prediction run only camera and vehicle). Predictions follow the
Cityscapes results convention: one folder, possibly nested, of
``<city>_<seq>_<frame>*.png``.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .errors import DatasetError
from .geo import GeoPose
from .labels import decode_labels

#: ``<city>_<seq>_<frame>``: seq and frame are six digits in Cityscapes; a city name has no underscore.
_NAME = re.compile(r"(?P<city>[^_/\\]+)_(?P<seq>\d{6})_(?P<frame>\d{6})")
#: The fine-annotated splits, the ones ``"all"`` stands for (train_extra has coarse labels only).
FINE_SPLITS = ("train", "val", "test")
ALL = "all"
#: The label encodings a label PNG on disk can have (the ``--label-encoding`` choices).
LABEL_ENCODINGS = ("labelIds", "trainIds", "color")

#: Folder and file suffix of each per-frame file, as Cityscapes names them.
_LAYOUT = {
    "image": ("leftImg8bit", "_leftImg8bit.png"),
    "label_ids": ("gtFine", "_gtFine_labelIds.png"),
    "camera": ("camera", "_camera.json"),
    "vehicle": ("vehicle", "_vehicle.json"),
}

#: Vehicle JSON fields in the order and spelling of Cityscapes, with the VehicleState attribute each fills.
VEHICLE_FIELDS = (
    ("gpsHeading", "heading_deg"),
    ("gpsLatitude", "lat"),
    ("gpsLongitude", "lon"),
    ("outsideTemperature", "outside_temperature"),
    ("speed", "speed"),
    ("yawRate", "yaw_rate"),
)


@dataclass(frozen=True)
class FrameRef:
    """One frame of a split: its name parts and the paths of its files (``None`` where absent)."""

    split: str
    city: str
    seq: str
    frame: str
    image: Path | None = None
    label_ids: Path | None = None
    camera: Path | None = None
    vehicle: Path | None = None

    @property
    def name(self) -> str:
        """``<city>_<seq>_<frame>``, the key every Cityscapes file and prediction of this frame starts with."""
        return f"{self.city}_{self.seq}_{self.frame}"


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


def parse_name(filename: str) -> tuple[str, str, str] | None:
    """``(city, seq, frame)`` from a Cityscapes file name, or ``None`` when it does not start with one."""
    match = _NAME.match(filename)
    return (match["city"], match["seq"], match["frame"]) if match else None


class CityscapesDataset:
    """A Cityscapes-layout tree at ``root``; reads directory listings only, never file contents."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"dataset root {self.root} is not a directory")
        if not any((self.root / folder).is_dir() for folder, _ in _LAYOUT.values()):
            raise DatasetError(f"{self.root} has none of the Cityscapes folders "
                               f"{', '.join(folder for folder, _ in _LAYOUT.values())}")

    def __repr__(self) -> str:
        return f"CityscapesDataset({str(self.root)!r})"

    def splits(self) -> list[str]:
        """The split folders present under any of the layout folders, sorted."""
        found: set[str] = set()
        for folder, _ in _LAYOUT.values():
            base = self.root / folder
            if base.is_dir():
                found.update(p.name for p in base.iterdir() if p.is_dir())
        return sorted(found)

    def _resolve_splits(self, split: str) -> list[str]:
        present = self.splits()
        if split == ALL:
            return [s for s in FINE_SPLITS if s in present]
        if split not in present:
            raise DatasetError(f"split {split!r} not in {self.root} (present: {', '.join(present) or 'none'})")
        return [split]

    def cities(self, split: str) -> list[str]:
        """The city folders of ``split`` (``"all"``: of train, val and test), sorted."""
        found: set[str] = set()
        for name in self._resolve_splits(split):
            for folder, _ in _LAYOUT.values():
                base = self.root / folder / name
                if base.is_dir():
                    found.update(p.name for p in base.iterdir() if p.is_dir())
        return sorted(found)

    def frames(self, split: str, cities: Sequence[str] | None = None) -> list[FrameRef]:
        """Every frame of ``split`` (optionally only ``cities``), sorted by name then split.

        ``split="all"`` means train, val and test together (the finely annotated
        Cityscapes splits; the paper's study used train and val). A requested city
        that is in none of the splits is an error, so a typo does not give an empty run.
        """
        names = self._resolve_splits(split)
        wanted = None if cities is None else list(cities)
        if wanted is not None:
            known = set(self.cities(split))
            missing = [c for c in wanted if c not in known]
            if missing:
                raise DatasetError(f"city {', '.join(missing)} not in split {split!r} of {self.root} "
                                   f"(present: {', '.join(sorted(known)) or 'none'})")
        refs: list[FrameRef] = []
        for split_name in names:
            found: dict[tuple[str, str, str], dict[str, Path]] = {}
            for key, (folder, suffix) in _LAYOUT.items():
                base = self.root / folder / split_name
                if not base.is_dir():
                    continue
                for city_dir in sorted(p for p in base.iterdir() if p.is_dir()):
                    if wanted is not None and city_dir.name not in wanted:
                        continue
                    for path in city_dir.glob(f"*{suffix}"):
                        parts = parse_name(path.name)
                        if parts is None or path.name != f"{parts[0]}_{parts[1]}_{parts[2]}{suffix}":
                            continue
                        if parts[0] != city_dir.name:
                            raise DatasetError(f"{path} is named for city {parts[0]!r} but lies in {city_dir.name!r}")
                        found.setdefault(parts, {})[key] = path
            refs.extend(FrameRef(split_name, *parts, **paths) for parts, paths in found.items())
        refs.sort(key=lambda r: (r.name, r.split))
        return refs


def read_vehicle(path: str | Path) -> VehicleState:
    """A Cityscapes ``*_vehicle.json``; a missing file, bad JSON or a missing/non-finite field is a DatasetError."""
    path = Path(path)
    data = _read_json(path)
    values: dict[str, float] = {}
    for key, attr in VEHICLE_FIELDS:
        if key not in data:
            raise DatasetError(f"{path}: vehicle JSON has no {key!r}")
        try:
            value = float(data[key])
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: {key} is not a number: {data[key]!r}") from None
        if not math.isfinite(value):
            raise DatasetError(f"{path}: {key} is not finite: {value}")
        values[attr] = value
    if not (-90.0 <= values["lat"] <= 90.0 and -180.0 <= values["lon"] <= 180.0):
        raise DatasetError(f"{path}: GPS position out of range: {values['lat']}, {values['lon']}")
    return VehicleState(**values)


def write_vehicle(path: str | Path, state: VehicleState) -> None:
    """Write ``state`` as Cityscapes does: the six fields, sorted, indented by four spaces."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(state.to_json_dict(), indent=4, sort_keys=True) + "\n")


def _read_json(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def find_predictions(directory: str | Path) -> dict[str, Path]:
    """Predictions in the Cityscapes results convention: ``name → path`` for every ``<city>_<seq>_<frame>*.png``.

    The folder is searched recursively (result folders are often split by city).
    Two files for one frame are an error: which one to score would be a guess.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise DatasetError(f"predictions folder {directory} is not a directory")
    found: dict[str, Path] = {}
    for path in sorted(directory.rglob("*.png")):
        parts = parse_name(path.name)
        if parts is None or not path.is_file():
            continue
        name = "_".join(parts)
        if name in found:
            raise DatasetError(f"two predictions for frame {name}: {found[name]} and {path}")
        found[name] = path
    return found


def read_label_png(path: str | Path, encoding: str = "labelIds") -> np.ndarray:
    """A label PNG in ``encoding`` (``labelIds``, ``trainIds`` or ``color``) as labelIds (H×W uint8).

    OpenCV reads colour PNGs in BGR order; the channels are swapped back here, so
    ``color`` means the Cityscapes palette in RGB as it is stored in the file.
    """
    path = Path(path)
    if encoding not in LABEL_ENCODINGS:
        raise DatasetError(f"label encoding must be labelIds, trainIds or color, not {encoding!r}")
    flag = cv2.IMREAD_COLOR if encoding == "color" else cv2.IMREAD_UNCHANGED
    image = _imread(path, flag)
    if encoding == "color":
        return decode_labels(image, "color_bgr")
    if image.ndim == 3:
        raise DatasetError(f"{path}: a {encoding} label PNG must have one channel (8-bit grey), it has "
                           f"{image.shape[2]} (an RGB or palette PNG; for colour-coded labels use the color encoding)")
    if image.dtype != np.uint8:
        raise DatasetError(f"{path}: a {encoding} label PNG must be 8-bit, it is {image.dtype}")
    return decode_labels(image, encoding)


def read_image(path: str | Path) -> np.ndarray:
    """A camera image (``leftImg8bit``) as H×W×3 RGB uint8 (decoded in that order: no channel swap)."""
    return _imread(Path(path), cv2.IMREAD_COLOR_RGB)


def _imread(path: Path, flag: int) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"missing file {path}")
    image = cv2.imread(str(path), flag)
    if image is None:
        raise DatasetError(f"cannot decode image {path}")
    return image


__all__ = [
    "ALL", "FINE_SPLITS", "LABEL_ENCODINGS", "CityscapesDataset", "FrameRef", "VehicleState", "find_predictions",
    "parse_name", "read_image", "read_label_png", "read_vehicle", "write_vehicle",
]
