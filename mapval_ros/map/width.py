"""Carriageway width of an OSM way from its tags: the one place that reads width and lanes tags.

Order (METHOD.md): ``width:carriageway``, then ``width`` (both the paved surface
for cars when mapped on a road), then the sum of ``width:lanes``, then the lane
count × lane width, then the per-class default for a one- or two-way road. A tag
that does not parse or gives an implausible value is rejected and the next source
is tried, so a typo never becomes a 200 m road.
"""
from __future__ import annotations

import re
from enum import IntEnum
from typing import Mapping

from .config import RoadConfig

FOOT_M = 0.3048
INCH_M = 0.0254

_METRIC = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)\s*(m|meters?|metres?|cm|km)?$")
_IMPERIAL = re.compile(r"^(?:(\d+(?:\.\d*)?)\s*(?:'|ft|feet|foot))?\s*(?:(\d+(?:\.\d*)?)\s*(?:\"|''|in|inch|inches))?$")
_METRIC_SCALE = {None: 1.0, "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0, "cm": 0.01, "km": 1000.0}
_ONEWAY_YES = frozenset({"yes", "true", "1", "-1", "reversible", "alternating"})
_ONEWAY_JUNCTIONS = frozenset({"roundabout", "circular"})


class WidthSource(IntEnum):
    """Where a way's width came from (stored per road, counted by ``mapval map info``)."""

    DEFAULT = 0
    TAG = 1
    LANE_WIDTHS = 2
    LANES = 3


def parse_length(text: str | None) -> float | None:
    """A length tag in metres: "7", "7 m", "7.5m", "7,5", "24'", "12'6\"", "3 ft"; None when it does not parse.

    A comma is read as a decimal point (a common European way of writing "7,5");
    ranges ("3-4"), lists ("5;6") and words ("narrow") are rejected.
    """
    if text is None:
        return None
    s = text.strip().lower().replace(",", ".")
    if not s:
        return None
    m = _METRIC.match(s)
    if m:
        return float(m.group(1)) * _METRIC_SCALE[m.group(2)]
    m = _IMPERIAL.match(s)
    if m and (m.group(1) or m.group(2)):
        return float(m.group(1) or 0.0) * FOOT_M + float(m.group(2) or 0.0) * INCH_M
    return None


def parse_lanes(text: str | None, max_lanes: int) -> int | None:
    """A lane count 1..max_lanes, or None ("2;3", "0", "many" and 40 are rejected)."""
    if text is None:
        return None
    s = text.strip()
    if not s.isdigit():
        return None
    n = int(s)
    return n if 1 <= n <= max_lanes else None


def is_oneway(tags: Mapping[str, str], highway: str, config: RoadConfig) -> bool:
    """One-way for the width table: an explicit oneway tag, a roundabout, or a class that implies it."""
    value = tags.get("oneway")
    if value is not None:
        return value.strip().lower() in _ONEWAY_YES
    return tags.get("junction") in _ONEWAY_JUNCTIONS or highway in config.implied_oneway


def _plausible(width: float | None, config: RoadConfig) -> float | None:
    lo, hi = config.width_range_m
    return width if width is not None and lo <= width <= hi else None


def _lane_count(tags: Mapping[str, str], oneway: bool, config: RoadConfig) -> int | None:
    """``lanes`` (all directions); else ``lanes:forward`` + ``lanes:backward`` (+ ``lanes:both_ways``).

    On a two-way road with only one of forward/backward tagged, the other direction
    counts as one lane.
    """
    lanes = parse_lanes(tags.get("lanes"), config.max_lanes)
    if lanes is not None:
        return lanes
    forward = parse_lanes(tags.get("lanes:forward"), config.max_lanes)
    backward = parse_lanes(tags.get("lanes:backward"), config.max_lanes)
    if forward is None and backward is None:
        return None
    if oneway:
        total = (forward or 0) + (backward or 0)
    else:
        total = (forward or 1) + (backward or 1)
    total += parse_lanes(tags.get("lanes:both_ways"), config.max_lanes) or 0
    return total if total <= config.max_lanes else None


def way_width(tags: Mapping[str, str], highway: str, config: RoadConfig) -> tuple[float, WidthSource, bool]:
    """(width in metres, its source, whether a width tag was present but rejected) for a road way."""
    rejected = False
    for key in ("width:carriageway", "width"):
        if key in tags:
            width = _plausible(parse_length(tags[key]), config)
            if width is not None:
                return width, WidthSource.TAG, rejected
            rejected = True
    if "width:lanes" in tags:
        parts = [parse_length(p) for p in tags["width:lanes"].split("|")]
        if parts and all(p is not None and p > 0 for p in parts):
            width = _plausible(sum(parts), config)
            if width is not None:
                return width, WidthSource.LANE_WIDTHS, rejected
    oneway = is_oneway(tags, highway, config)
    lanes = _lane_count(tags, oneway, config)
    if lanes is not None:
        width = _plausible(lanes * config.lane_width_m, config)
        if width is not None:
            return width, WidthSource.LANES, rejected
    two_way, one_way = config.default_width_m[highway]
    return (one_way if oneway else two_way), WidthSource.DEFAULT, rejected
