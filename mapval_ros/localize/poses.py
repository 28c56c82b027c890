"""``poses.csv``: corrected poses per frame, from ``mapval localize``, read by ``validate --poses`` and the converter.

The first eight columns are the contract (``frame,lat,lon,heading_deg,shift_m,
dice_before,dice_after,confidence``); the rest say why and how sure. A frame
that could not be corrected keeps its GPS pose in ``lat,lon,heading_deg``,
``corrected`` is 0 and ``reason`` says why, so a reader may use every row's
pose as it stands. Headings are compass degrees (clockwise from north), as in
the Cityscapes vehicle JSON; ``heading_change_deg`` is the ENU yaw change
(counter-clockwise positive).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ..dataset import FrameRef
from ..errors import DatasetError
from ..geo import GeoPose
from .result import LocalizationResult

COLUMNS = (
    "frame",
    "lat",
    "lon",
    "heading_deg",
    "shift_m",
    "dice_before",
    "dice_after",
    "confidence",
    "corrected",
    "reason",
    "method",
    "shift_along_m",
    "shift_across_m",
    "heading_change_deg",
    "confidence_along",
    "confidence_across",
    "gps_lat",
    "gps_lon",
    "gps_heading_deg",
    "candidates",
    "time_ms",
)
REQUIRED = ("frame", "lat", "lon", "heading_deg")
#: The columns every ``mapval localize`` file starts with (the contract).
CONTRACT = COLUMNS[:8]


def format_number(value: float, digits: int) -> str:
    """A CSV number with ``digits`` decimals; NaN (and inf) as ``nan``, the way readers expect an undefined metric."""
    return "nan" if not math.isfinite(value) else f"{value:.{digits}f}"


def result_row(frame: str, result: LocalizationResult) -> list[str]:
    """One ``poses.csv`` row (the ``COLUMNS`` order)."""
    r = result
    return [
        frame,
        f"{r.pose.lat:.10f}",
        f"{r.pose.lon:.10f}",
        f"{r.pose.heading_deg:.6f}",
        format_number(r.shift_m, 3),
        format_number(r.dice_before, 6),
        format_number(r.dice_after, 6),
        format_number(r.confidence, 6),
        str(int(r.corrected)),
        r.reason,
        r.method,
        format_number(r.shift_along_m, 3),
        format_number(r.shift_across_m, 3),
        format_number(r.heading_change_deg, 4),
        format_number(r.confidence_along, 6),
        format_number(r.confidence_across, 6),
        f"{r.gps.lat:.9f}",
        f"{r.gps.lon:.9f}",
        f"{r.gps.heading_deg:.4f}",
        str(r.candidates),
        format_number(1e3 * r.time_s, 2),
    ]


class PosesWriter:
    """Writes ``poses.csv`` rows into a text stream (opened with ``newline=""``), the header first."""

    def __init__(self, stream: IO[str]) -> None:
        self._writer = csv.writer(stream)
        self._writer.writerow(COLUMNS)

    def write(self, frame: str, result: LocalizationResult) -> None:
        self._writer.writerow(result_row(frame, result))


def written_by_localize(path: Path) -> bool:
    """Whether ``path`` starts with the header ``mapval localize`` writes: poses corrected on a map, which take up
    its offsets (an uncorrected frame keeps its GPS fix), unlike poses precise on their own (RTK, a localization
    stack). False when it cannot be read (its reader says why)."""
    try:
        with path.open(newline="") as f:
            header = next(csv.reader(f), [])
    except (OSError, UnicodeDecodeError):
        return False
    return tuple(header[: len(CONTRACT)]) == CONTRACT


@dataclass(frozen=True)
class PoseRecord:
    """One row of a poses file: the pose to use and, where the file has them, how it was found."""

    frame: str
    pose: GeoPose
    corrected: bool
    fields: dict[str, str]


def read_poses(path: str | Path) -> dict[str, PoseRecord]:
    """Frame name → its record. Needs at least ``frame,lat,lon,heading_deg``; other columns are kept as text.

    Raises :class:`~mapval_ros.errors.DatasetError` for a missing file, a missing
    column, a duplicate frame or a pose that is not a finite number.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            text = f.read()
    except OSError as exc:
        raise DatasetError(f"cannot read poses file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a poses file (not text)") from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in REQUIRED if c not in (reader.fieldnames or ())]
    if missing:
        raise DatasetError(f"{path}: not a poses file, missing column(s) {', '.join(missing)}")
    records: dict[str, PoseRecord] = {}
    for line, row in enumerate(reader, start=2):
        name = (row["frame"] or "").strip()
        try:
            lat, lon, heading = (float(row[c]) for c in ("lat", "lon", "heading_deg"))
        except (TypeError, ValueError):
            lat = lon = heading = math.nan
        if not name or not all(math.isfinite(v) for v in (lat, lon, heading)) or abs(lat) > 90 or abs(lon) > 180:
            raise DatasetError(f"{path}:{line}: needs a frame name and a finite lat, lon, heading_deg")
        if name in records:
            raise DatasetError(f"{path}:{line}: frame {name} appears twice")
        corrected = (row.get("corrected") or "1").strip() not in ("0", "false", "False")
        records[name] = PoseRecord(name, GeoPose.from_compass(lat, lon, heading), corrected, dict(row))
    return records


class PoseFile:
    """The poses of a ``poses.csv`` as a :class:`~mapval_ros.dataset.PoseSource`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.records = read_poses(self.path)

    def pose(self, frame: FrameRef) -> GeoPose:
        record = self.records.get(frame.name)
        if record is None:
            raise DatasetError(f"no pose for {frame.name} in {self.path}")
        return record.pose
