"""The rows of ``mapval validate``'s CSVs, typed: a dataclass per CSV whose fields are its columns, in order.

A row holds numbers as numbers (the summary reads a frame's dice off its row, not
off the text); :func:`cells` is the one place that turns a row into CSV text, with
the decimals each column's field declares and ``nan`` for an undefined metric.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the validation modules import OpenCV; ``mapval validate --help`` needs none of them
    from ..geo import GeoPose
    from ..validation.attribution import RoadError
    from ..validation.metrics import Metrics


def _decimals(n: int) -> Any:
    """A float column written with ``n`` decimals (a dataclass field carrying the number)."""
    return field(metadata={"decimals": n})


def cells(row: Any) -> list[str]:
    """A row's CSV text in its columns' order: floats to their field's decimals (``nan`` where not finite),
    None as an empty cell, the rest as ``str`` gives."""
    text = []
    for f in fields(row):
        value = getattr(row, f.name)
        if "decimals" in f.metadata:
            text.append(f"{value:.{f.metadata['decimals']}f}" if math.isfinite(value) else "nan")
        else:
            text.append("" if value is None else str(value))
    return text


def columns(row_type: type) -> tuple[str, ...]:
    """The CSV header of a row dataclass: its field names."""
    return tuple(f.name for f in fields(row_type))


@dataclass(frozen=True)
class MetricsRow:
    """One frame's row of the metrics CSV: where it was validated and what the overlay gave (areas in m²)."""

    frame: str
    split: str
    city: str
    lat: float = _decimals(8)
    lon: float = _decimals(8)
    heading_deg: float = _decimals(4)
    ios: float = _decimals(6)
    iom: float = _decimals(6)
    dice: float = _decimals(6)
    tp_area_m2: float = _decimals(3)
    fp_area_m2: float = _decimals(3)
    fn_area_m2: float = _decimals(3)
    map_area_m2: float = _decimals(3)
    occluded_map_area_m2: float = _decimals(3)
    visible_area_m2: float = _decimals(3)
    note: str = ""

    @classmethod
    def of(cls, frame: str, split: str, city: str, pose: GeoPose, m: Metrics) -> MetricsRow:
        return cls(
            frame,
            split,
            city,
            pose.lat,
            pose.lon,
            pose.heading_deg,
            m.ios,
            m.iom,
            m.dice,
            m.tp_area_m2,
            m.fp_area_m2,
            m.fn_area_m2,
            m.map_cells * m.cell_area,
            m.occluded_map_cells * m.cell_area,
            m.visible_area_m2,
            m.note,
        )


@dataclass(frozen=True)
class RoadRow:
    """One row of ``--attribution``: a road's error areas in a frame; FP off the map has no way id and no class."""

    frame: str
    way_id: int | None
    name: str
    highway: str
    fp_m2: float = _decimals(3)
    fn_m2: float = _decimals(3)

    @classmethod
    def of(cls, frame: str, road: RoadError) -> RoadRow:
        return cls(frame, road.way_id, road.label if road.off_map else road.name, road.highway, road.fp_m2, road.fn_m2)


COLUMNS = columns(MetricsRow)
#: ``--attribution``: one row per frame and road with errors; way_id and highway are empty for FP off the map.
ATTRIBUTION_COLUMNS = columns(RoadRow)
