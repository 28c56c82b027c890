"""The roads the predictions miss and invent most often across the dataset, from each frame's errors by road.

Per frame, the record keeps every map road with false-positive or false-negative
area of the prediction against the map (:mod:`~mapval_ros.validation.attribution`;
``way_id`` None is FP off the map). Across the studied frames, the same way id
adds up whichever frames (and maps) it is seen in: the frames in which it has more
than :data:`FLOOR_M2` of that kind of error (less is a few cells along an edge,
not a missed street) and its total area. The name and class are the first
non-empty ones seen; a road without a name is shown by its id.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..dataset.atomic_output import AtomicOutput
from ..validation.attribution import Attribution
from .record import FrameRecord

#: A road entry of a frame's record, and the roads summary: JSON values.
Record = dict[str, Any]
#: Error area (m²) above which a frame counts for a road.
FLOOR_M2 = 1.0
#: Roads in each table of the report.
TOP = 10
#: ``roads.csv``: one row per studied frame and road with errors, as ``mapval validate --attribution`` writes.
CSV_COLUMNS = ("frame", "way_id", "name", "highway", "fp_m2", "fn_m2")


def frame_roads(attribution: Attribution) -> list[dict[str, object]]:
    """A frame's errors by road as JSON values for its record, most error first."""
    return [
        {
            "way_id": r.way_id,
            "name": r.name,
            "highway": r.highway,
            "fp_m2": round(r.fp_m2, 4),
            "fn_m2": round(r.fn_m2, 4),
        }
        for r in attribution.roads
    ]


@dataclass
class RoadTotal:
    """One road's error of one kind over the dataset."""

    way_id: int
    name: str
    highway: str
    frames: int = 0
    area_m2: float = 0.0

    @property
    def label(self) -> str:
        return f"{self.name} (way {self.way_id})" if self.name else f"way {self.way_id}"

    def to_dict(self) -> dict[str, object]:
        return {
            "way_id": self.way_id,
            "name": self.name,
            "highway": self.highway,
            "frames": self.frames,
            "area_m2": round(self.area_m2, 3),
        }


def _entries(records: Iterable[FrameRecord]) -> Iterable[tuple[str, Record]]:
    for record in records:
        for entry in record.roads:
            yield record.frame, entry


def most_often(
    records: Iterable[FrameRecord], kind: str, floor_m2: float = FLOOR_M2, top: int = TOP
) -> list[RoadTotal]:
    """The ``top`` map roads with ``kind`` (``fn`` or ``fp``) error above ``floor_m2`` in the most frames (then by
    total area, then by way id); roads that never pass the floor are left out."""
    roads: dict[int, RoadTotal] = {}
    for _, entry in _entries(records):
        if entry["way_id"] is None:
            continue
        road = roads.setdefault(int(entry["way_id"]), RoadTotal(int(entry["way_id"]), "", ""))
        road.name = road.name or str(entry["name"])  # from any frame it is seen in, with either kind of error
        road.highway = road.highway or str(entry["highway"])
        area = float(entry[f"{kind}_m2"])
        road.frames += area > floor_m2
        road.area_m2 += area
    ranked = sorted((r for r in roads.values() if r.frames), key=lambda r: (-r.frames, -r.area_m2, r.way_id))
    return ranked[:top]


def off_map(records: Iterable[FrameRecord], floor_m2: float = FLOOR_M2) -> dict[str, object]:
    """FP off the map over the dataset: the frames with more than ``floor_m2`` of it, and its total area."""
    areas = [float(e["fp_m2"]) for _, e in _entries(records) if e["way_id"] is None]
    return {"frames": sum(a > floor_m2 for a in areas), "fp_m2": round(sum(areas), 3)}


def roads_summary(records: list[FrameRecord]) -> dict[str, object]:
    """The ``roads`` key of ``summary.json``: the most missed and most invented roads, and FP off the map."""
    return {
        "floor_m2": FLOOR_M2,
        "most_missed": [r.to_dict() for r in most_often(records, "fn")],
        "most_invented": [r.to_dict() for r in most_often(records, "fp")],
        "off_map_fp": off_map(records),
    }


def write_roads_csv(records: list[FrameRecord], path: Path) -> None:
    """``roads.csv``: every frame's roads with errors, frames by name, each frame's roads most error first."""
    with AtomicOutput(path) as out:
        writer = csv.writer(out.file)
        writer.writerow(CSV_COLUMNS)
        for frame, e in sorted(_entries(records), key=lambda fe: fe[0]):
            way = e["way_id"]
            name = e["name"] if way is not None else "off-map"
            writer.writerow(
                [frame, "" if way is None else way, name, e["highway"], f"{e['fp_m2']:.3f}", f"{e['fn_m2']:.3f}"]
            )
        out.commit()


def roads_markdown(data: Record) -> list[str]:
    """The report's section on the roads most often missed and invented (``data``: :func:`roads_summary`)."""
    floor = data["floor_m2"]
    lines = [
        "## Roads most often missed and invented",
        "",
        "Each error cell of a prediction against the map, named by its map road (false negatives: the road "
        "the cell lies on; false positives: the nearest road within 4 m, else off the map), over the studied "
        f"frames; *frames* counts those with more than {floor:g} m² of that error on the road (`roads.csv`: "
        "every frame's roads).",
        "",
    ]
    for key, kind, what in (
        ("most_missed", "FN", "missed (false negatives)"),
        ("most_invented", "FP", "invented (false positives)"),
    ):
        lines += [f"Most often {what}:", "", f"| road | way id | class | frames | {kind} m² |", "|---|---|---|---|---|"]
        for r in data[key]:
            road = RoadTotal(r["way_id"], r["name"], r["highway"])
            lines.append(f"| {road.label} | {r['way_id']} | {r['highway']} | {r['frames']} | {r['area_m2']:.1f} |")
        if not data[key]:
            lines.append(f"| none above {floor:g} m² | | | | |")
        lines.append("")
    off = data["off_map_fp"]
    lines += [f"False positives off the map: {off['fp_m2']:.1f} m², above {floor:g} m² in {off['frames']} frames.", ""]
    return lines
