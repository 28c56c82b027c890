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

A corrupted file must not become plausible numbers, so the readers check each
field for what it can be (:func:`read_vehicle`, :func:`read_label_png`,
:class:`~mapval_ros.validation.camera.CameraModel`) and :func:`check_frame` checks a frame's
files against each other; every command that reads frames (validate, localize,
the converter) skips a frame that fails, with the reason.
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..validation.camera import CameraModel
from ..errors import DatasetError
from ..geo import GeoPose
from ..validation.labels import decode_labels, invalid_label_pixels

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

#: A label image may be its camera calibration's size or smaller by an integer factor up to this
#: (a network's 1024×512 output of a 2048×1024 camera; 128×64 at most 16× smaller).
MAX_LABEL_DOWNSCALE = 16
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_JPEG_SIGNATURE = b"\xff\xd8\xff"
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


def _read_json(path: Path) -> dict:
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
    A file that is not a PNG (a JPEG renamed: lossy, so its edges are colours no
    label has) or holds any value that is no label of ``encoding`` is a DatasetError.
    """
    path = Path(path)
    if encoding not in LABEL_ENCODINGS:
        raise DatasetError(f"label encoding must be labelIds, trainIds or color, not {encoding!r}")
    data = _read_bytes(path)
    _require_png(path, data[:8].tobytes())
    image = _decode(path, data, cv2.IMREAD_COLOR if encoding == "color" else cv2.IMREAD_UNCHANGED)
    if encoding != "color" and image.ndim == 3:
        raise DatasetError(f"{path}: a {encoding} label PNG must have one channel (8-bit grey), it has "
                           f"{image.shape[2]} (an RGB or palette PNG; for colour-coded labels use the color encoding)")
    if image.dtype != np.uint8:
        raise DatasetError(f"{path}: a {encoding} label PNG must be 8-bit, it is {image.dtype}")
    decoded_as = "color_bgr" if encoding == "color" else encoding
    count, example = invalid_label_pixels(image, decoded_as)
    if count:
        shown = f"#{example:06x}" if encoding == "color" else str(example)
        raise DatasetError(f"{path}: {count} pixels ({100.0 * count / (image.shape[0] * image.shape[1]):.2g} %) "
                           f"hold no {encoding} label (e.g. {shown}): corrupt, or another encoding")
    return decode_labels(image, decoded_as)


def _require_png(path: Path, head: bytes) -> None:
    if head[:8] == _PNG_SIGNATURE:
        return
    kind = "a JPEG file" if head[:3] == _JPEG_SIGNATURE else "not a PNG file"
    raise DatasetError(f"{path}: {kind} (labels must be a lossless PNG)")


def png_size(path: str | Path) -> tuple[int, int]:
    """Width and height from a PNG's header (24 bytes read); DatasetError when it is not a PNG."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(24)
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None
    _require_png(path, head)
    if len(head) < 24 or head[12:16] != b"IHDR":
        raise DatasetError(f"{path}: a PNG without its header (truncated?)")
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if width == 0 or height == 0:
        raise DatasetError(f"{path}: a PNG of {width}×{height} pixels")
    return width, height


@dataclass(frozen=True)
class FrameCheck:
    """A frame whose files passed :func:`check_frame`: its calibration and (when asked) its vehicle state."""

    camera: CameraModel
    vehicle: VehicleState | None


def check_frame(frame: FrameRef, prediction: Path | None = None, *, ground_truth: bool = True,
                vehicle: bool = True) -> FrameCheck:
    """Check what a frame's files say before any is decoded; raise DatasetError (or CalibrationError) with the reason.

    - the camera JSON: present, and a calibration that projects (:class:`CameraModel`);
    - the vehicle JSON (with ``vehicle``): present and plausible (:func:`read_vehicle`);
    - the ground truth (with ``ground_truth``) and ``prediction``: PNG files of the
      calibrated size or smaller by an integer factor up to :data:`MAX_LABEL_DOWNSCALE`;
      the ground truth is also the size of the frame's camera image (Cityscapes
      labels every pixel of it), a prediction that size or a downscale of it.

    The label values themselves are checked where they are decoded (:func:`read_label_png`).
    """
    if frame.camera is None:
        raise DatasetError(f"no camera JSON for {frame.name}")
    camera = CameraModel.from_json(frame.camera)
    state = None
    if vehicle:
        if frame.vehicle is None:
            raise DatasetError(f"no vehicle JSON for {frame.name}")
        state = read_vehicle(frame.vehicle)
    image_size = _image_size(frame)
    if ground_truth:
        if frame.label_ids is None:
            raise DatasetError(f"no gtFine labelIds for {frame.name}")
        size = _check_label_size(frame.label_ids, camera)
        if image_size is not None and size != image_size:
            raise DatasetError(f"{frame.label_ids}: ground truth is {size[0]}×{size[1]} but its camera image "
                               f"{frame.image} is {image_size[0]}×{image_size[1]}")
    if prediction is not None:
        size = _check_label_size(prediction, camera)
        if image_size is not None and _downscale(size, image_size) is None:
            raise DatasetError(f"{prediction}: prediction is {size[0]}×{size[1]}, not the size of the camera image "
                               f"{frame.image} ({image_size[0]}×{image_size[1]}) or an integer downscale of it")
    return FrameCheck(camera, state)


def _image_size(frame: FrameRef) -> tuple[int, int] | None:
    """The camera image's size, or None where the frame has none or it is unreadable (it is not needed then)."""
    if frame.image is None:
        return None
    try:
        return png_size(frame.image)
    except DatasetError:
        return None


def _downscale(size: tuple[int, int], full: tuple[int, int]) -> int | None:
    """k when ``size`` is ``full`` divided by an integer k ≤ MAX_LABEL_DOWNSCALE on both axes, else None."""
    (w, h), (fw, fh) = size, full
    k = fw // w
    return k if 1 <= k <= MAX_LABEL_DOWNSCALE and w * k == fw and h * k == fh else None


def _check_label_size(path: Path, camera: CameraModel) -> tuple[int, int]:
    size = png_size(path)
    if _downscale(size, camera.image_size) is None:
        w, h = camera.image_size
        raise DatasetError(f"{path}: label image is {size[0]}×{size[1]}, not the calibrated {w}×{h} or that divided "
                           f"by an integer up to {MAX_LABEL_DOWNSCALE}")
    return size


def read_image(path: str | Path) -> np.ndarray:
    """A camera image (``leftImg8bit``) as H×W×3 RGB uint8 (decoded in that order: no channel swap)."""
    path = Path(path)
    return _decode(path, _read_bytes(path), cv2.IMREAD_COLOR_RGB)


def _read_bytes(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"missing file {path}")
    try:
        return np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None


def _decode(path: Path, data: np.ndarray, flag: int) -> np.ndarray:
    """Decode with OpenCV; what libpng or libjpeg print about a damaged file goes into the error, not on stderr.

    The codecs write to the process's stderr (file descriptor 2) directly, so it
    is pointed at a temporary file for the call: one thread decodes at a time.
    """
    with tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        try:
            image = cv2.imdecode(data, flag) if data.size else None
        except cv2.error as exc:  # e.g. a header promising more pixels than OpenCV decodes
            image = None
            captured.write(" ".join(str(exc).split()).encode())
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if image is not None:
            return image
        captured.seek(0)
        said = " ".join(captured.read(400).decode(errors="replace").split())
    raise DatasetError(f"cannot decode image {path}" + (f" ({said})" if said else ""))


__all__ = [
    "ALL", "FINE_SPLITS", "LABEL_ENCODINGS", "MAX_LABEL_DOWNSCALE", "CityscapesDataset", "FrameCheck", "FrameRef",
    "VehicleState", "check_frame", "find_predictions", "parse_name", "png_size", "read_image", "read_label_png",
    "read_vehicle", "write_vehicle",
]
