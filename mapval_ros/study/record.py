"""One frame's record in the study: the columns of ``frames.csv`` (but the study's own), and its errors by road.

A field is ``None`` where it was not measured (a dropped frame has only its name,
split, city, ``dropped`` and ``note``) and NaN where it was measured but is
undefined (dice with no road in the view). ``frames.jsonl`` keeps that
difference: a ``None`` field is left out of the line, a NaN is ``null``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, get_type_hints

#: ``dropped`` of a frame that is in the study, and of one that could not be studied (reason in ``note``).
STUDIED = "no"
UNUSABLE = "error"


@dataclass
class FrameRecord:
    """What one frame's study measured; ``roads`` (its errors by road, :mod:`.roads`) is not a CSV column.

    ``not_judged`` is ``""`` for a studied frame the node would judge, else the reason it would not
    (:func:`~mapval_ros.map.coverage.no_road_near`): such a frame is measured (the map repair learns the roads the
    map lacks from it) but neither reported nor in the threshold fit.
    """

    frame: str
    split: str
    city: str
    dropped: str
    map: int | None = None
    lat: float | None = None
    lon: float | None = None
    heading_deg: float | None = None
    corrected: int | None = None
    shift_m: float | None = None
    confidence: float | None = None
    dice_before: float | None = None
    dice_gt: float | None = None
    ios_gt: float | None = None
    iom_gt: float | None = None
    dice_pred: float | None = None
    ios_pred: float | None = None
    iom_pred: float | None = None
    fp_area_m2: float | None = None
    fn_area_m2: float | None = None
    ident_fp_cells: int | None = None
    ident_fn_cells: int | None = None
    true_fp_cells: int | None = None
    true_fn_cells: int | None = None
    hit_fp_cells: int | None = None
    hit_fn_cells: int | None = None
    cell_area_m2: float | None = None
    not_judged: str | None = None
    note: str = ""
    roads: list[dict[str, Any]] = field(default_factory=list)

    @property
    def studied(self) -> bool:
        return self.dropped == STUDIED

    @property
    def judged(self) -> bool:
        """Studied, and judged as the node would (a road of the map near its pose)."""
        return self.studied and not self.not_judged

    def number(self, name: str) -> float:
        """A numeric field as a float, NaN where not measured."""
        value = getattr(self, name)
        return math.nan if value is None else float(value)

    def to_json(self) -> dict[str, Any]:
        """The record as one ``frames.jsonl`` line's object: fields not measured are left out, NaN is None."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or (f.name == "roads" and not value and not self.studied):
                continue
            out[f.name] = None if isinstance(value, float) and not math.isfinite(value) else value
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> FrameRecord:
        """The inverse of :meth:`to_json` (``null`` is a NaN, a missing field not measured)."""
        values: dict[str, Any] = {k: (math.nan if v is None and k in _FLOAT else v) for k, v in data.items()}
        return cls(**values)


_HINTS = get_type_hints(FrameRecord)
#: The record's fields in ``frames.csv`` order, before the study's own columns (``note`` goes last).
COLUMNS = tuple(f.name for f in fields(FrameRecord) if f.name not in ("roads", "note"))
TEXT = frozenset(name for name, hint in _HINTS.items() if hint in (str, str | None))
INTEGER = frozenset(name for name, hint in _HINTS.items() if hint == (int | None))
_FLOAT = frozenset(name for name, hint in _HINTS.items() if hint == (float | None))
